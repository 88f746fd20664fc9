"""Side by side on one budget of wall time: amtc's default run and the SB3 peers at their best
(TD3 + HER and SAC + HER as tuned by :mod:`benchmarks.learning.peer_tuning`), several seeds each,
scored on the fresh test set. Who is ahead, and when?

``python -m benchmarks.learning.learning_speed [--minutes 12] [--seeds 0 1 2] [--peers NAME ...]
[--jobs 2] [--out DIR] [--work DIR] [--amtc-config PRESET] [--note TEXT] [key=value ...]``

- **amtc**: ``python -m amtc.train --config PRESET seed=S threads=1 key=value ...``, stopped (SIGINT,
  a clean stop) ``--minutes`` after its run folder appears, unless it ended first. For a budget
  longer than the preset's run, pass ``episodes=N``: nothing in training depends on the number of
  episodes but where it ends.
- **Peers** (``--peers``, default :data:`~benchmarks.learning.peer_configs.BEST`):
  :mod:`benchmarks.learning.sb3_her` with ``--evaluate held-out``, evaluated with the same function
  on exactly the run's held-out and test sets; each stops itself after ``--minutes``.
- Each (learner, seed) is one process with one torch thread, ``--jobs`` of them at once (2 on the
  2 cores), so each has one core. Each clock starts when its learner's setup is done and counts its
  evaluations; when the time is up each finishes the step (SB3) or batch (amtc) in progress and the
  evaluation then due.
- **Scores**: test success (``test_success_rate``: the goals drawn like the held-out ones from
  ``eval.test_seed``; no setting of amtc or of a peer was chosen on them), with the held-out success
  and both racetrack successes (test and held-out) beside it. Per learner: the median over seeds of
  the final figures, and of the wall time and env steps at which test success first reached 0.5 and
  0.8 (a seed that never did counts as later than any; the median is "not reached" when half the
  seeds or more did not).
  Beside the final figures, the **late** ones: each seed's mean over its evaluations in the last
  tenth of its run (:data:`LATE_FRACTION`), as one evaluation of 50 goals moves by several goals
  from one to the next; and the mean test success in each tenth of the run, to show who is ahead
  when.
- **The ratio**, against the strongest peer (the highest median final test success): for each seed,
  amtc's wall time to first reach that peer's final test success divided by the peer's wall time,
  and the median over seeds. Below 1, amtc gets there first.
- **Figure**: test success against env steps (amtc's count the teachers' steps; a log axis, as amtc
  takes 5-15 times the peers' steps in the same time) and against wall time, each seed a thin line
  and the median over seeds a thick one.

Each (learner, seed) lands in ``--out/raw/`` as soon as it ends (``LEARNER_seedS.csv``, its record,
amtc's config), so an interrupted comparison goes on with the runs still missing when run again
(one cut short starts over); ``learning_speed.md``, ``.png`` and ``.json`` are written once none is
missing. Needs the ``bench`` extra (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import shlex
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from statistics import median

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amtc.runs.config import load_config
from amtc.runs.files import atomic_write_bytes
from amtc.runs.sections import ConfigError
from benchmarks.learning.peer_configs import BEST, label, peer
from benchmarks.learning.processes import Learner, LearnerFailed, interrupt_on_sigterm, run_learners

THRESHOLDS = (0.5, 0.8)
LATE_FRACTION = 0.1
TENTHS = 10
RATES = ("test", "held_out", "test_racetrack", "held_out_racetrack")
AMTC = "amtc"
PREFIX = "learning_speed"
DEFAULT_OUT = "benchmarks/results/learning/peers/minutes12"
DEFAULT_WORK = "runs/learning_speed"


class BenchmarkError(Exception):
    """Bad arguments, or an output folder that cannot be written: the message says which."""


@dataclass(frozen=True)
class Point:
    """One evaluation: the learner's clock (s), its env steps, its success rates."""

    wall_time: float
    env_steps: int
    test: float
    held_out: float
    test_racetrack: float | None
    student_env_steps: int | None = None
    held_out_racetrack: float | None = None


def display_name(learner: str) -> str:
    return "amtc" if learner == AMTC else label(learner)


# Curves ----------------------------------------------------------------------------------------


def _number(value: str | None) -> float | None:
    return None if value in (None, "", "None") else float(value)


def read_curve(path: str | Path) -> list[Point]:
    """The evaluations of a CSV (amtc's ``metrics.csv`` or :mod:`benchmarks.learning.sb3_her`'s), in time order."""
    points = []
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            student = _number(row.get("student_env_steps"))
            points.append(Point(float(row["wall_time"]), int(float(row["env_steps"])), float(row["test_success_rate"]),
                                float(row["success_rate"]), _number(row.get("test_racetrack_success_rate")),
                                None if student is None else int(student), _number(row.get("racetrack_success_rate"))))
    return sorted(points, key=lambda point: point.wall_time)


def first_reaching(curve: Sequence[Point], threshold: float) -> Point | None:
    """The first evaluation whose test success is at least ``threshold``; None if none is."""
    return next((point for point in curve if point.test >= threshold), None)


def within(curve: Sequence[Point], start: float, end: float) -> list[Point]:
    """The evaluations from ``start`` up to ``end`` (fractions of the run's wall time, which the last
    evaluation ends); the span that ends the run holds its last evaluation."""
    length = curve[-1].wall_time
    return [point for point in curve
            if length * start <= point.wall_time and (point.wall_time < length * end or end >= 1)]


def late_means(curve: Sequence[Point], fraction: float = LATE_FRACTION) -> dict:
    """The mean success over the evaluations in the last ``fraction`` of the run's wall time (the last
    evaluation always among them), and how many there were."""
    late = within(curve, 1 - fraction, 1.0)
    values = {key: [getattr(point, key) for point in late] for key in RATES}
    return {"evaluations": len(late), "from_wall_time": late[0].wall_time,
            **{key: None if None in rates else float(np.mean(rates)) for key, rates in values.items()}}


def tenths(curve: Sequence[Point], parts: int = TENTHS) -> list[float | None]:
    """The mean test success over the evaluations in each of ``parts`` equal spans of the run's wall
    time (None for a span without one); the last span is the late one of :func:`late_means`."""
    spans = [within(curve, part / parts, (part + 1) / parts) for part in range(parts)]
    return [float(np.mean([point.test for point in span])) if span else None for span in spans]


def _median_of(values: Sequence[float | None]) -> float | None:
    """The median; None where any value is missing."""
    return None if None in values else median(values)


def _median_or_none(values: Sequence[float | None]) -> float | None:
    """The median, where None (never) is later than any value; None when the median is a None."""
    ordered = sorted(values, key=lambda value: (value is None, value or 0.0))
    middle = ordered[(len(ordered) - 1) // 2: len(ordered) // 2 + 1]
    return None if not ordered or any(value is None for value in middle) else float(np.mean(middle))


def summarise(curves: dict[str, dict[int, list[Point]]]) -> dict:
    """Per learner: each seed's final and best figures and threshold times, and their medians; the
    strongest peer and the ratio against it."""
    summary: dict = {"learners": {}}
    for name, seeds in curves.items():
        per_seed = {}
        for seed, curve in seeds.items():
            final = curve[-1]
            per_seed[seed] = {
                "evaluations": len(curve), "final": vars(final), "late": late_means(curve), "tenths": tenths(curve),
                "best_test": max(point.test for point in curve),
                "reached": {str(threshold): None if (point := first_reaching(curve, threshold)) is None
                            else vars(point) for threshold in THRESHOLDS}}
        finals = [part["final"] for part in per_seed.values()]
        lates = [part["late"] for part in per_seed.values()]
        summary["learners"][name] = {
            "seeds": per_seed,
            "median": {
                **{key: _median_of([final[key] for final in finals]) for key in RATES},
                "late": {key: _median_of([late[key] for late in lates]) for key in RATES},
                "tenths": [_median_of(span) for span in zip(*(part["tenths"] for part in per_seed.values()))],
                "env_steps": median(final["env_steps"] for final in finals),
                "wall_time": median(final["wall_time"] for final in finals),
                "reached": {key: {unit: _median_or_none([None if part["reached"][key] is None
                                                         else part["reached"][key][unit] for part in per_seed.values()])
                                  for unit in ("wall_time", "env_steps")}
                            for key in map(str, THRESHOLDS)}}}
    peers = [name for name in curves if name != AMTC]
    strongest = max(peers, key=lambda name: summary["learners"][name]["median"]["test"]) if peers else None
    summary["strongest_peer"] = strongest
    summary["ratio"] = None if strongest is None else ratio_against(curves[AMTC], curves[strongest])
    return summary


def ratio_against(amtc: dict[int, list[Point]], rival: dict[int, list[Point]]) -> dict:
    """For each seed both have: amtc's wall time to reach the rival's final test success over the
    rival's wall time; and the median over seeds (None, "not reached", where amtc never did)."""
    per_seed = {}
    for seed in sorted(set(amtc) & set(rival)):
        target = rival[seed][-1]
        matched = first_reaching(amtc[seed], target.test)
        per_seed[seed] = {"rival_final_test": target.test, "rival_wall_time": target.wall_time,
                          "amtc_wall_time": None if matched is None else matched.wall_time,
                          "ratio": None if matched is None or target.wall_time <= 0
                          else matched.wall_time / target.wall_time}
    return {"seeds": per_seed, "median": _median_or_none([part["ratio"] for part in per_seed.values()])}


# Report ----------------------------------------------------------------------------------------


def _rate(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _steps(point: dict | Point) -> str:
    data = vars(point) if isinstance(point, Point) else point
    text = f"{data['env_steps']}"
    if data.get("student_env_steps") is not None:
        text += f" ({data['student_env_steps']})"
    return text


def _reached(reached: dict, seeds: int, per_seed: dict) -> str:
    hits = sum(part is not None for part in per_seed)
    if reached["wall_time"] is None:
        return f"not reached ({hits}/{seeds} seeds)"
    return f"{reached['wall_time']:.0f} s / {reached['env_steps']:.0f} ({hits}/{seeds} seeds)"


def ratio_lines(summary: dict) -> list[str]:
    strongest, ratio = summary["strongest_peer"], summary["ratio"]
    if strongest is None:
        return ["No peer ran: no ratio."]
    lines = [f"Strongest peer: {display_name(strongest)} (median final test success "
             f"{_rate(summary['learners'][strongest]['median']['test'])}).", ""]
    for seed, part in ratio["seeds"].items():
        reach = ("never reached it" if part["amtc_wall_time"] is None
                 else f"first reached it after {part['amtc_wall_time']:.0f} s (ratio {part['ratio']:.2f})")
        lines.append(f"- seed {seed}: the peer ended at {_rate(part['rival_final_test'])} after "
                     f"{part['rival_wall_time']:.0f} s; amtc {reach}.")
    median_ratio = ratio["median"]
    lines += ["", f"Median ratio: {'not reached' if median_ratio is None else f'{median_ratio:.2f}'}."]
    return lines


def markdown(curves: dict[str, dict[int, list[Point]]], summary: dict, record: dict) -> str:
    lines = [
        "# Learning speed: amtc against the SB3 peers at their best", "",
        f"`{record['command']}`, on {record['cores']} cores, {record['jobs']} learners at once, each one process "
        f"with one torch thread and {record['budget_s']:.0f} s on its own clock."
        + (f" Note: {record['note'].rstrip('.')}." if record["note"] else ""), "",
        f"Goals: `make_eval_sets` of the amtc config `{record['amtc_config']}` ({record['sets']}). "
        f"SB3 {record['sb3_version']}. Commands, one per learner and seed: "
        + "; ".join(f"`{command}`" for command in record["commands"]) + ".", "",
        "## Final figures (median over seeds; each seed in brackets)", "",
        "| learner | seeds | test success | held-out success | test racetrack | held-out racetrack | env steps "
        "| wall time (s) |",
        "|---|---|---|---|---|---|---|---|"]
    for name, part in summary["learners"].items():
        seeds = part["seeds"]
        each = ", ".join(_rate(seed["final"]["test"]) for seed in seeds.values())
        each_held = ", ".join(_rate(seed["final"]["held_out"]) for seed in seeds.values())
        lines.append(f"| {display_name(name)} | {', '.join(map(str, seeds))} "
                     f"| {_rate(part['median']['test'])} ({each}) "
                     f"| {_rate(part['median']['held_out'])} ({each_held}) | {_rate(part['median']['test_racetrack'])} "
                     f"| {_rate(part['median']['held_out_racetrack'])} "
                     f"| {part['median']['env_steps']:.0f} | {part['median']['wall_time']:.0f} |")
    lines += ["", "## Late figures: the mean over each seed's evaluations in the last tenth of its run "
              "(median over seeds; each seed in brackets)", "",
              "| learner | evaluations (each seed) | test success | held-out success | test racetrack "
              "| held-out racetrack |",
              "|---|---|---|---|---|---|"]
    for name, part in summary["learners"].items():
        lates = [seed["late"] for seed in part["seeds"].values()]
        cells = [f"{_rate(part['median']['late'][key])} ({', '.join(_rate(late[key]) for late in lates)})"
                 for key in RATES]
        lines.append(f"| {display_name(name)} | {', '.join(str(late['evaluations']) for late in lates)} "
                     f"| {' | '.join(cells)} |")
    minutes = record["budget_s"] / 60 / TENTHS
    lines += ["", "## Test success in each tenth of the run (the mean over each seed's evaluations in it; "
              "median over seeds)", "",
              "| learner | " + " | ".join(f"{minutes * part:g}-{minutes * (part + 1):g} min" for part in range(TENTHS))
              + " |",
              "|---|" + "---|" * TENTHS]
    for name, part in summary["learners"].items():
        lines.append(f"| {display_name(name)} | " + " | ".join(map(_rate, part["median"]["tenths"])) + " |")
    lines += ["", "## Time and env steps to 0.5 and 0.8 test success (median over seeds)", "",
              "| learner | 0.5 reached at (s / env steps) | 0.8 reached at (s / env steps) |", "|---|---|---|"]
    for name, part in summary["learners"].items():
        cells = [_reached(part["median"]["reached"][key], len(part["seeds"]),
                          [seed["reached"][key] for seed in part["seeds"].values()]) for key in map(str, THRESHOLDS)]
        lines.append(f"| {display_name(name)} | {cells[0]} | {cells[1]} |")
    lines += ["", "amtc's env steps count the teachers' steps.", "", *ratio_lines(summary), "",
              f"![test success against env steps and wall time]({PREFIX}.png)", "",
              "## Every evaluation", "",
              "| learner | seed | wall time (s) | env steps | test success | held-out success | test racetrack "
              "| held-out racetrack |",
              "|---|---|---|---|---|---|---|---|"]
    for name, seeds in curves.items():
        for seed, curve in seeds.items():
            for point in curve:
                lines.append(f"| {display_name(name)} | {seed} | {point.wall_time:.1f} | {_steps(point)} "
                             f"| {_rate(point.test)} | {_rate(point.held_out)} | {_rate(point.test_racetrack)} "
                             f"| {_rate(point.held_out_racetrack)} |")
    return "\n".join(lines) + "\n"


def median_curve(curves: Sequence[list[Point]], axis: str, points: int = 80,
                 log: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The median over seeds of the latest test success at each x, where every seed has started
    and none has ended; with ``log`` the x are spaced evenly on a log axis."""
    starts = max(getattr(curve[0], axis) for curve in curves)
    ends = min(getattr(curve[-1], axis) for curve in curves)
    spacing = np.geomspace if log else np.linspace
    grid = spacing(starts, ends, points) if ends > starts else np.array([ends])
    values = [[next(point.test for point in reversed(curve) if getattr(point, axis) <= x) for x in grid]
              for curve in curves]
    return grid, np.median(np.array(values), axis=0)


def plot(curves: dict[str, dict[int, list[Point]]], path: Path) -> None:
    fig, panels = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for colour, (name, seeds) in zip(colours, curves.items()):
        for axis, panel, scale, log in (("env_steps", panels[0], 1.0, True), ("wall_time", panels[1], 1 / 60, False)):
            for curve in seeds.values():
                panel.plot([getattr(point, axis) * scale for point in curve], [point.test for point in curve],
                           color=colour, linewidth=0.8, alpha=0.35)
            grid, middle = median_curve(list(seeds.values()), axis, log=log)
            panel.plot(grid * scale, middle, color=colour, linewidth=2.2, label=display_name(name))
    for panel, label_text in zip(panels, ("env steps", "wall time (min)")):
        for threshold in THRESHOLDS:
            panel.axhline(threshold, color="grey", linewidth=0.8, linestyle=":")
        panel.set_xlabel(label_text)
        panel.grid(alpha=0.3)
    panels[0].set_xscale("log")
    panels[0].set_ylabel("test success")
    panels[0].set_ylim(-0.03, 1.03)
    panels[0].set_title("against env steps (log scale)")
    panels[1].set_title("against wall time")
    panels[0].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# Running ---------------------------------------------------------------------------------------


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.learning.learning_speed", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=12.0, help="wall time each learner gets (default 12)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                        help="seeds of every learner (default 0 1 2)")
    parser.add_argument("--peers", nargs="*", default=[BEST["td3"], BEST["sac"]],
                        help=f"peer configurations (default {BEST['td3']} {BEST['sac']}; none: amtc alone)")
    parser.add_argument("--jobs", type=int, default=2, help="learners at once, one core each (default 2)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--work", default=DEFAULT_WORK, help=f"runs in progress and logs (default {DEFAULT_WORK})")
    parser.add_argument("--amtc-config", default="default", help="amtc preset or YAML file (default: default)")
    parser.add_argument("--sb3-eval-every-steps", type=int, default=5000,
                        help="a peer is evaluated every this many env steps ... (default 5000)")
    parser.add_argument("--sb3-eval-every-seconds", type=float, default=60.0,
                        help="... or this many seconds, whichever comes first (default 60)")
    parser.add_argument("--note", default="", help="a sentence for the table's header, e.g. what else ran")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="amtc config overrides")
    return parser.parse_args(argv)


def _check_arguments(args: argparse.Namespace) -> None:
    if not args.minutes > 0:
        raise BenchmarkError(f"--minutes must be positive, got {args.minutes}")
    if any(seed < 0 for seed in args.seeds) or len(set(args.seeds)) != len(args.seeds):
        raise BenchmarkError(f"--seeds must be distinct and non-negative, got {args.seeds}")
    if args.jobs < 1:
        raise BenchmarkError(f"--jobs must be at least 1, got {args.jobs}")
    if args.sb3_eval_every_steps < 1 or not args.sb3_eval_every_seconds > 0:
        raise BenchmarkError("--sb3-eval-every-steps and --sb3-eval-every-seconds must be positive")
    try:
        for name in args.peers:
            peer(name)
    except ValueError as error:
        raise BenchmarkError(str(error)) from error
    if args.peers:
        try:
            import stable_baselines3  # noqa: F401
        except ImportError as error:
            raise BenchmarkError('stable-baselines3 is missing: pip install -e ".[bench]"') from error


def _output_folder(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise BenchmarkError(f"--out {out} is a file; name a folder")
    try:
        (out / "raw").mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BenchmarkError(f"cannot make --out {out}: {error.strerror}") from error
    if not os.access(out, os.W_OK):
        raise BenchmarkError(f"--out {out} is not writable")
    return out


def _sb3_version() -> str | None:
    try:
        import stable_baselines3
    except ImportError:
        return None
    return stable_baselines3.__version__


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    try:
        _check_arguments(args)
        config = load_config(args.amtc_config, [f"seed={args.seeds[0]}", *args.overrides])
        out = _output_folder(args.out)
    except (BenchmarkError, ConfigError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    interrupt_on_sigterm()
    budget_s, work, raw = args.minutes * 60, Path(args.work), out / "raw"
    names = [AMTC, *args.peers]

    def commands(name: str, seed: int) -> tuple[list[str], Path | None]:
        if name == AMTC:
            run = work / f"amtc_seed{seed}"
            return ([sys.executable, "-m", "amtc.train", "--config", args.amtc_config, "--out", str(run),
                     f"seed={seed}", "threads=1", *args.overrides, "log.progress_bar=false"], run / "config.yaml")
        return ([sys.executable, "-m", "benchmarks.learning.sb3_her", "--minutes", str(args.minutes), "--seed",
                 str(seed), "--csv", str(work / f"{name}_seed{seed}.csv"), "--peer", name, "--evaluate", "held-out",
                 "--amtc-config", args.amtc_config, "--eval-every-steps", str(args.sb3_eval_every_steps),
                 "--eval-every-seconds", str(args.sb3_eval_every_seconds), *args.overrides], None)

    def shown(command: Sequence[str]) -> str:
        return shlex.join(["python", *command[1:]])

    learners = []
    for seed in args.seeds:
        for name in names:
            if not (raw / f"{name}_seed{seed}.csv").exists():
                command, clock = commands(name, seed)
                if name == AMTC and (work / f"amtc_seed{seed}").exists():
                    shutil.rmtree(work / f"amtc_seed{seed}")
                learners.append(Learner(f"{name}_seed{seed}", tuple(command), work / f"{name}_seed{seed}.log",
                                        budget_s, clock))

    def finished(learner: Learner) -> None:
        name, seed = learner.name.rsplit("_seed", 1)
        source = work / (f"amtc_seed{seed}/metrics.csv" if name == AMTC else f"{learner.name}.csv")
        if name == AMTC:
            config_file = work / f"amtc_seed{seed}" / "config.yaml"
            atomic_write_bytes(raw / f"{learner.name}_config.yaml", config_file.read_bytes())
        atomic_write_bytes(raw / f"{learner.name}.json", json.dumps(
            {"command": shown(learner.command), "budget_s": budget_s,
             "finished": datetime.datetime.now().isoformat(timespec="seconds"),
             "load_average": os.getloadavg()[0]}, indent=2).encode())
        atomic_write_bytes(raw / f"{learner.name}.csv", source.read_bytes())  # last: the learner is done
        print(f"learning_speed: {learner.name} done", file=sys.stderr)

    print(f"learning_speed: {len(learners)} of {len(names) * len(args.seeds)} learners to run, {args.jobs} at once, "
          f"{budget_s:.0f} s each; logs in {work}", file=sys.stderr)
    try:
        run_learners(learners, args.jobs, finished)
    except LearnerFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: the learners in progress stopped; run the same command again to go on", file=sys.stderr)
        return 130
    curves = {name: {seed: read_curve(raw / f"{name}_seed{seed}.csv") for seed in args.seeds} for name in names}
    empty = [f"{name} seed {seed}" for name, seeds in curves.items() for seed, curve in seeds.items() if not curve]
    if empty:
        print(f"error: no evaluation from {', '.join(empty)}: see their logs in {work}", file=sys.stderr)
        return 1
    reach = "at least 2" if config.eval.max_goal_distance is None else f"2-{config.eval.max_goal_distance:g}"
    record = {"command": shlex.join(["python", "-m", "benchmarks.learning.learning_speed", *argv]),
              "written": datetime.datetime.now().isoformat(timespec="seconds"), "cores": os.cpu_count(),
              "jobs": args.jobs, "budget_s": budget_s, "seeds": args.seeds, "peers": args.peers, "note": args.note,
              "amtc_config": args.amtc_config, "sb3_version": _sb3_version(),
              "sets": (f"test: {config.eval.test_goals} goals in the {config.game.layout} layout, {reach} m from the "
                       f"start, seed {config.eval.test_seed}, {config.eval.test_racetrack_goals} racetrack goals; "
                       f"held-out: {config.eval.train_goals} goals, seed {config.eval.seed}; "
                       f"{config.eval.max_steps} steps an attempt"),
              "commands": [json.loads((raw / f"{name}_seed{seed}.json").read_text())["command"]
                           for seed in args.seeds for name in names]}
    summary = summarise(curves)
    plot(curves, out / f"{PREFIX}.png")
    atomic_write_bytes(out / f"{PREFIX}.json", json.dumps({"record": record, "summary": summary}, indent=2).encode())
    table = markdown(curves, summary, record)
    atomic_write_bytes(out / f"{PREFIX}.md", table.encode())
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
