"""Side by side, for the same wall time: amtc's default run and SB3's TD3 + HER on the same
held-out goals. How fast does each learn, in env steps and in seconds?

``python -m benchmarks.learning.learning_speed [--minutes 12] [--seed 0]
[--out benchmarks/results/learning] [--amtc-config PRESET] [--note TEXT] [key=value ...]``

- amtc: ``python -m amtc.train --config PRESET seed=S key=value ...`` as the preset says (its own
  evaluations land in its ``metrics.csv``), stopped (SIGINT, a clean stop) ``--minutes`` after
  its run folder appears, unless it finished first.
- SB3: :mod:`benchmarks.learning.sb3_her`, TD3 + ``HerReplayBuffer`` on
  ``GoalReachingEnv(observation_format="goal_dict")`` with goals drawn like the run's held-out
  ones, evaluated with the same function on exactly the run's held-out sets
  (:func:`amtc.experiment.builders.make_eval_sets` of the same config); it stops itself after
  ``--minutes``.
- Both start at once, one process each with one torch thread, so on 2 cores each has one. Each
  clock starts when its learner's setup is done and counts its evaluations; when the time is up
  each finishes the step (SB3) or batch (amtc) in progress and the evaluation then due.
- Figures: held-out success against env steps (amtc's count the teachers' steps; a dashed line
  shows the student's alone) and against wall time; the wall time and env steps at which each
  first reached 0.5 and 0.8 ("not reached" otherwise); and amtc's wall time to first reach SB3's
  final success divided by SB3's wall time (the goal: at most 0.5).

Nothing in ``--out`` changes until both runs have ended; then it gets ``learning_speed.md`` (the
table), ``learning_speed.png``, ``learning_speed.json`` (the figures), and the raw data:
``learning_speed_amtc.csv`` (the run's ``metrics.csv``), ``learning_speed_amtc_config.yaml``,
``learning_speed_sb3.csv`` and both logs. Needs the ``bench`` extra (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import datetime
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from amtc.experiment.config import ConfigError, load_config
from amtc.experiment.files import atomic_write_bytes

THRESHOLDS = (0.5, 0.8)
AMTC, SB3 = "amtc", "sb3"
LABELS = {AMTC: "amtc", SB3: "SB3 TD3 + HER"}
PREFIX = "learning_speed"
DEFAULT_OUT = "benchmarks/results/learning"
"""Where the files go without ``--out`` (relative to the folder the command runs in)."""
STOP_GRACE_S = 300.0
"""How long a stopped amtc run may take to save its checkpoint and exit."""
STARTUP_LIMIT_S = 600.0
"""How long a learner may take to start before the benchmark gives up on it."""
POLL_S = 0.2


class BenchmarkError(Exception):
    """A learner failed or the output folder cannot be written: the message says which."""


@dataclass(frozen=True)
class Point:
    """One evaluation: the learner's clock (s), its env steps, its held-out success rates."""

    wall_time: float
    env_steps: int
    success: float
    racetrack: float | None
    student_env_steps: int | None = None


# Curves ----------------------------------------------------------------------------------------


def _number(value: str) -> float | None:
    return None if value in ("", "None") else float(value)


def read_curve(path: str | Path) -> list[Point]:
    """The evaluations of a CSV (amtc's ``metrics.csv`` or :mod:`benchmarks.learning.sb3_her`'s), in time order."""
    points = []
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            student = row.get("student_env_steps")
            points.append(Point(float(row["wall_time"]), int(float(row["env_steps"])), float(row["success_rate"]),
                                _number(row.get("racetrack_success_rate", "")),
                                None if student in (None, "") else int(float(student))))
    return sorted(points, key=lambda point: point.wall_time)


def first_reaching(curve: Sequence[Point], threshold: float) -> Point | None:
    """The first evaluation whose held-out success is at least ``threshold``; None if none is."""
    return next((point for point in curve if point.success >= threshold), None)


def summarise(curves: dict[str, list[Point]]) -> dict:
    """Final and best success, the thresholds' times and steps, and the ratio the goal is set on."""
    summary: dict = {}
    for name, curve in curves.items():
        final = curve[-1] if curve else None
        summary[name] = {
            "evaluations": len(curve),
            "final": None if final is None else vars(final),
            "best_success": max((point.success for point in curve), default=None),
            "reached": {str(threshold): None if (point := first_reaching(curve, threshold)) is None
                        else vars(point) for threshold in THRESHOLDS},
        }
    sb3_final = curves[SB3][-1] if curves[SB3] else None
    ratio = None
    if sb3_final is not None:
        matched = first_reaching(curves[AMTC], sb3_final.success)
        ratio = {"sb3_final_success": sb3_final.success, "sb3_wall_time": sb3_final.wall_time,
                 "amtc_wall_time": None if matched is None else matched.wall_time,
                 "ratio": None if matched is None or sb3_final.wall_time <= 0
                 else matched.wall_time / sb3_final.wall_time}
    summary["amtc_time_to_sb3_final"] = ratio
    return summary


# Report ----------------------------------------------------------------------------------------


def _rate(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _seconds(value: float) -> str:
    return f"{value:.1f}"


def _steps(point: dict | Point, with_student: bool) -> str:
    data = vars(point) if isinstance(point, Point) else point
    text = f"{data['env_steps']}"
    if with_student and data.get("student_env_steps") is not None:
        text += f" ({data['student_env_steps']})"
    return text


def _reached(point: dict | None, with_student: bool) -> str:
    if point is None:
        return "not reached"
    return f"{_seconds(point['wall_time'])} s / {_steps(point, with_student)}"


def ratio_line(ratio: dict | None, budget_s: float) -> str:
    if ratio is None:
        return "SB3 made no evaluation: no ratio."
    target = _rate(ratio["sb3_final_success"])
    if ratio["amtc_wall_time"] is None:
        return (f"amtc did not reach SB3's final held-out success ({target}) within {_seconds(budget_s)} s; "
                f"SB3 took {_seconds(ratio['sb3_wall_time'])} s. Ratio: not reached (goal: at most 0.5).")
    return (f"amtc first reached SB3's final held-out success ({target}) after "
            f"{_seconds(ratio['amtc_wall_time'])} s; SB3 took {_seconds(ratio['sb3_wall_time'])} s. "
            f"Ratio: {ratio['ratio']:.2f} (goal: at most 0.5).")


def markdown(curves: dict[str, list[Point]], summary: dict, record: dict) -> str:
    lines = [
        "# Learning speed: amtc against SB3's TD3 + HER",
        "",
        f"`{record['command']}`, started {record['started']} on {record['cores']} cores "
        f"(load average {record['load_start']:.2f} at the start, {record['load_end']:.2f} at the end). "
        f"Each learner: one process, one torch thread, {_seconds(record['budget_s'])} s on its own clock; "
        f"both ran at once. {record['note']}".rstrip(),
        "",
        f"Held-out goals: `make_eval_sets` of the amtc config `{record['amtc_config']}` "
        f"({record['held_out']}). amtc: `{record['amtc_command']}`. SB3 {record['sb3_version']}: "
        "TD3 + HerReplayBuffer (future, 4 goals), batch 256, 1 gradient step per env step, the 7 car "
        "values + achieved/desired goal, goals drawn like the held-out ones from other seeds.",
        "",
        "| learner | evaluations | final held-out success | best | final racetrack | at (s / env steps) "
        "| 0.5 reached at (s / env steps) | 0.8 reached at (s / env steps) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in (AMTC, SB3):
        part, student = summary[name], name == AMTC
        final = part["final"]
        lines.append(
            f"| {LABELS[name]} | {part['evaluations']} | {_rate(final and final['success'])} "
            f"| {_rate(part['best_success'])} | {_rate(final and final['racetrack'])} "
            f"| {'-' if final is None else _reached(final, student)} "
            f"| {_reached(part['reached']['0.5'], student)} | {_reached(part['reached']['0.8'], student)} |")
    lines += ["", "amtc's env steps count the teachers' steps; the student's own are in brackets.", "",
              ratio_line(summary["amtc_time_to_sb3_final"], record["budget_s"]), "",
              f"![held-out success against env steps and wall time]({PREFIX}.png)", "",
              "## Every evaluation", "",
              "| learner | wall time (s) | env steps | held-out success | racetrack success |",
              "|---|---|---|---|---|"]
    for name in (AMTC, SB3):
        for point in curves[name]:
            lines.append(f"| {LABELS[name]} | {_seconds(point.wall_time)} | {_steps(point, name == AMTC)} "
                         f"| {_rate(point.success)} | {_rate(point.racetrack)} |")
    return "\n".join(lines) + "\n"


def plot(curves: dict[str, list[Point]], path: Path) -> None:
    fig, (by_steps, by_time) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    colours = {AMTC: "tab:blue", SB3: "tab:orange"}
    for name, curve in curves.items():
        if not curve:
            continue
        success = [point.success for point in curve]
        by_steps.plot([point.env_steps for point in curve], success, "o-", color=colours[name], label=LABELS[name])
        if name == AMTC and all(point.student_env_steps is not None for point in curve):
            by_steps.plot([point.student_env_steps for point in curve], success, "o--", color=colours[name],
                          alpha=0.5, label="amtc, student's steps only")
        by_time.plot([point.wall_time / 60 for point in curve], success, "o-", color=colours[name],
                     label=LABELS[name])
    for axis, label in ((by_steps, "env steps"), (by_time, "wall time (min)")):
        for threshold in THRESHOLDS:
            axis.axhline(threshold, color="grey", linewidth=0.8, linestyle=":")
        axis.set_xlabel(label)
        axis.grid(alpha=0.3)
    by_steps.set_ylabel("held-out success")
    by_steps.set_ylim(-0.03, 1.03)
    by_steps.set_title("against env steps")
    by_time.set_title("against wall time")
    by_steps.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# Running ---------------------------------------------------------------------------------------


def _log_tail(path: Path, lines: int = 20) -> str:
    text = path.read_text(errors="replace").splitlines() if path.exists() else []
    return "\n".join(text[-lines:])


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.kill()
        process.wait()


def run_learners(amtc_command: list[str], sb3_command: list[str], amtc_run: Path, logs: dict[str, Path],
                 budget_s: float) -> None:
    """Start both learners at once; stop amtc ``budget_s`` after its run folder appears; raise
    :class:`BenchmarkError` with the log's tail if either fails."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with contextlib.ExitStack() as files:
        handles = {name: files.enter_context(open(path, "w")) for name, path in logs.items()}
        processes = {}
        try:
            processes[AMTC] = subprocess.Popen(amtc_command, stdout=handles[AMTC], stderr=subprocess.STDOUT, env=env)
            processes[SB3] = subprocess.Popen(sb3_command, stdout=handles[SB3], stderr=subprocess.STDOUT, env=env)
            launched = time.monotonic()
            amtc_started = stop_sent = None
            while any(process.poll() is None for process in processes.values()):
                now = time.monotonic()
                if amtc_started is None and (amtc_run / "config.yaml").exists():
                    amtc_started = now
                if processes[AMTC].poll() is None:
                    if stop_sent is None and amtc_started is not None and now >= amtc_started + budget_s:
                        processes[AMTC].send_signal(signal.SIGINT)
                        stop_sent = now
                    if stop_sent is not None and now > stop_sent + STOP_GRACE_S:
                        _stop(processes[AMTC])
                if now > launched + budget_s + STARTUP_LIMIT_S + STOP_GRACE_S:
                    raise BenchmarkError(f"the learners ran {STARTUP_LIMIT_S + STOP_GRACE_S:.0f} s past the budget")
                if processes[SB3].poll() not in (None, 0):
                    raise BenchmarkError(f"the SB3 run failed (exit {processes[SB3].returncode}):\n"
                                         f"{_log_tail(logs[SB3])}")
                amtc_code = processes[AMTC].poll()
                stopped = stop_sent is not None and amtc_code in (130, -signal.SIGINT)
                if amtc_code is not None and not (amtc_code == 0 or stopped):
                    raise BenchmarkError(f"the amtc run failed (exit {amtc_code}):\n{_log_tail(logs[AMTC])}")
                time.sleep(POLL_S)
        finally:
            for process in processes.values():
                _stop(process)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.learning.learning_speed", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=12.0, help="wall time each learner gets (default 12)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both learners (default 0)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--amtc-config", default="default", help="amtc preset or YAML file (default: default)")
    parser.add_argument("--sb3-eval-every-steps", type=int, default=5000,
                        help="SB3 is evaluated every this many env steps ... (default 5000)")
    parser.add_argument("--sb3-eval-every-seconds", type=float, default=60.0,
                        help="... or this many seconds, whichever comes first (default 60)")
    parser.add_argument("--note", default="", help="a sentence for the table's header, e.g. what else ran")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="amtc config overrides")
    return parser.parse_args(argv)


def _check_arguments(args: argparse.Namespace) -> None:
    if not args.minutes > 0:
        raise BenchmarkError(f"--minutes must be positive, got {args.minutes}")
    if args.seed < 0:
        raise BenchmarkError(f"--seed must be non-negative, got {args.seed}")
    if args.sb3_eval_every_steps < 1 or not args.sb3_eval_every_seconds > 0:
        raise BenchmarkError("--sb3-eval-every-steps and --sb3-eval-every-seconds must be positive")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as error:
        raise BenchmarkError('stable-baselines3 is missing: pip install -e ".[bench]"') from error


def _output_folder(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise BenchmarkError(f"--out {out} is a file; name a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BenchmarkError(f"cannot make --out {out}: {error.strerror}") from error
    if not os.access(out, os.W_OK):
        raise BenchmarkError(f"--out {out} is not writable")
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    overrides = [f"seed={args.seed}", *args.overrides]
    try:
        _check_arguments(args)
        config = load_config(args.amtc_config, overrides)
        out = _output_folder(args.out)
    except (BenchmarkError, ConfigError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    budget_s = args.minutes * 60
    reach = "at least 2" if config.eval.max_goal_distance is None else f"2-{config.eval.max_goal_distance:g}"
    held_out = (f"{config.eval.train_goals} goals in the {config.game.layout} layout, {reach} m from the start, "
                f"{config.eval.max_steps} steps an attempt, seed {config.eval.seed}; "
                f"{config.eval.racetrack_goals} racetrack goals")
    with tempfile.TemporaryDirectory(prefix="learning_speed-") as work:
        work = Path(work)
        amtc_run, sb3_csv = work / "amtc-run", work / "sb3.csv"
        logs = {AMTC: work / "amtc.log", SB3: work / "sb3.log"}
        amtc_command = [sys.executable, "-m", "amtc.train", "--config", args.amtc_config, "--out", str(amtc_run),
                        *overrides, "log.progress_bar=false"]
        sb3_command = [sys.executable, "-m", "benchmarks.learning.sb3_her", "--minutes", str(args.minutes),
                       "--seed", str(args.seed), "--csv", str(sb3_csv), "--amtc-config", args.amtc_config,
                       "--eval-every-steps", str(args.sb3_eval_every_steps),
                       "--eval-every-seconds", str(args.sb3_eval_every_seconds), *overrides]
        record = {"command": shlex.join(["python", "-m", "benchmarks.learning.learning_speed", *argv]),
                  "started": datetime.datetime.now().isoformat(timespec="seconds"), "cores": os.cpu_count(),
                  "load_start": os.getloadavg()[0], "budget_s": budget_s, "seed": args.seed, "note": args.note,
                  "amtc_config": args.amtc_config, "held_out": held_out,
                  "amtc_command": shlex.join(["python", "-m", "amtc.train", "--config", args.amtc_config, *overrides])}
        print(f"learning_speed: amtc and SB3 for {budget_s:.0f} s each, at once; logs in {work}", file=sys.stderr)
        try:
            run_learners(amtc_command, sb3_command, amtc_run, logs, budget_s)
        except BenchmarkError as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("interrupted: both learners stopped, nothing written", file=sys.stderr)
            return 130
        import stable_baselines3

        record.update(load_end=os.getloadavg()[0], sb3_version=stable_baselines3.__version__)
        metrics = amtc_run / "metrics.csv"
        if not metrics.exists():
            print(f"error: the amtc run wrote no metrics.csv:\n{_log_tail(logs[AMTC])}", file=sys.stderr)
            return 1
        curves = {AMTC: read_curve(metrics), SB3: read_curve(sb3_csv)}
        summary = summarise(curves)
        raw = {f"{PREFIX}_amtc.csv": metrics, f"{PREFIX}_amtc_config.yaml": amtc_run / "config.yaml",
               f"{PREFIX}_sb3.csv": sb3_csv, f"{PREFIX}_amtc.log": logs[AMTC], f"{PREFIX}_sb3.log": logs[SB3]}
        for name, source in raw.items():
            shutil.copyfile(source, out / name)
        plot(curves, out / f"{PREFIX}.png")
        atomic_write_bytes(out / f"{PREFIX}.json",
                           json.dumps({"record": record, "summary": summary}, indent=2).encode())
        table = markdown(curves, summary, record)
        atomic_write_bytes(out / f"{PREFIX}.md", table.encode())
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
