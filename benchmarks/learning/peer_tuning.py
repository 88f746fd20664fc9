"""Tune each SB3 peer on one declared budget, the same for both, before any comparison with amtc.

The budget:

- each peer's eight configurations (:data:`benchmarks.learning.peer_configs.GRIDS`), one run each,
  seed 0, ``--minutes`` (12) of wall time on one core, two runs at once on the 2 cores;
- training goals drawn like the held-out goals of the amtc preset (``default``), from seeds that no
  evaluation set uses;
- scored every 60 s on the tuning sets alone (:func:`benchmarks.learning.sb3_her.evaluation_sets`:
  50 goals drawn like the test ones from ``TUNING_SEED``, 20 racetrack goals from the next seed).
  Nothing here reads a held-out or a test goal.

A run's **score** is its mean tuning success (the 50 goals) over its last three evaluations, steadier
than its last one alone. The highest score wins, the earlier in the grid on a tie; the winner is what
:data:`~benchmarks.learning.peer_configs.BEST` must name (a test checks it against the committed runs).

``python -m benchmarks.learning.peer_tuning [--peer td3|sac|all] [--minutes 12] [--seed 0] [--jobs 2]
[--out benchmarks/results/learning/peers/tuning] [--work runs/peer_tuning] [--report-only]``

Each run's evaluations land in ``--out`` as ``NAME.csv`` (with ``NAME.json``: its command and budget)
as soon as it ends, so an interrupted tuning goes on with the runs still missing when the same command
is run again (a run cut short starts over; SIGINT and SIGTERM stop it cleanly). ``tuning.md`` and
``tuning.json`` report every peer whose grid is complete in ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from statistics import mean

from amtc.runs.files import atomic_write_bytes
from benchmarks.learning.peer_configs import GRIDS, LABELS, peer
from benchmarks.learning.processes import Learner, LearnerFailed, interrupt_on_sigterm, run_learners

DEFAULT_OUT = "benchmarks/results/learning/peers/tuning"
DEFAULT_WORK = "runs/peer_tuning"
AMTC_PRESET = "default"
SCORED_EVALUATIONS = 3
SCORE_COLUMN = "tuning_success_rate"


class TuningError(Exception):
    """Bad arguments, a budget that differs from the committed runs', or a failed run."""


def score(rows: Sequence[dict]) -> float:
    """The mean tuning success of the last :data:`SCORED_EVALUATIONS` evaluations."""
    if not rows:
        raise ValueError("a run with no evaluation has no score")
    return mean(float(row[SCORE_COLUMN]) for row in rows[-SCORED_EVALUATIONS:])


def winner(scores: dict[str, float]) -> str:
    """The highest score's name, the first in order on a tie."""
    return max(scores, key=lambda name: (scores[name], -list(scores).index(name)))


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def budget(minutes: float, seed: int) -> dict:
    return {"minutes": minutes, "seed": seed, "amtc_preset": AMTC_PRESET}


def check_budget(out: Path, name: str, expected: dict) -> bool:
    """Whether ``name`` has a committed run; a :class:`TuningError` if its budget is not ``expected``."""
    csv_path, record_path = out / f"{name}.csv", out / f"{name}.json"
    if not csv_path.exists():
        return False
    if not record_path.exists():
        raise TuningError(f"{csv_path} has no {record_path.name} saying its budget; remove it to rerun it")
    committed = json.loads(record_path.read_text())["budget"]
    if committed != expected:
        raise TuningError(f"{csv_path} ran on another budget ({committed}), not {expected}: "
                          f"tune every configuration on one budget (or pass another --out)")
    return True


def sb3_command(name: str, minutes: float, seed: int, csv_path: Path) -> list[str]:
    return [sys.executable, "-m", "benchmarks.learning.sb3_her", "--minutes", str(minutes), "--seed", str(seed),
            "--csv", str(csv_path), "--peer", name, "--evaluate", "tuning", "--amtc-config", AMTC_PRESET]


def results(out: Path, peers: Sequence[str]) -> dict:
    """Each peer's runs in ``out``: rows, scores and the winner."""
    summary = {}
    for algorithm in peers:
        runs = {name: read_rows(out / f"{name}.csv") for name in GRIDS[algorithm]}
        scores = {name: score(rows) for name, rows in runs.items()}
        summary[algorithm] = {
            "winner": winner(scores),
            "runs": {name: {"score": scores[name], "changes": peer(name).changes,
                            "env_steps": int(float(rows[-1]["env_steps"])), "evaluations": len(rows),
                            "final": float(rows[-1][SCORE_COLUMN]),
                            "best": max(float(row[SCORE_COLUMN]) for row in rows),
                            "final_racetrack": float(rows[-1]["tuning_racetrack_success_rate"])}
                     for name, rows in runs.items()},
        }
    return summary


def markdown(summary: dict, record: dict) -> str:
    lines = ["# Tuning the SB3 peers", "",
             f"`{record['command']}`. Budget: {record['budget']['minutes']:g} minutes of wall time on one core "
             f"for each configuration, seed {record['budget']['seed']}, two runs at once on the 2 cores; "
             f"training goals drawn like the `{AMTC_PRESET}` preset's held-out ones from seeds no evaluation set "
             "uses; scored on the tuning sets only (50 goals, 20 racetrack goals). Score: the mean tuning success "
             f"of the last {SCORED_EVALUATIONS} evaluations.", ""]
    for algorithm, part in summary.items():
        lines += [f"## {LABELS[algorithm]}", "",
                  "| configuration | changes | env steps | evaluations | score | final | best | final racetrack |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, run in part["runs"].items():
            shown = f"**{name}**" if name == part["winner"] else name
            lines.append(f"| {shown} | {run['changes']} | {run['env_steps']} | {run['evaluations']} "
                         f"| {run['score']:.3f} | {run['final']:.2f} | {run['best']:.2f} "
                         f"| {run['final_racetrack']:.2f} |")
        lines += ["", f"Best: **{part['winner']}**.", ""]
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.learning.peer_tuning", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--peer", choices=[*GRIDS, "all"], default="all")
    parser.add_argument("--minutes", type=float, default=12.0, help="wall time of each run (default 12)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2, help="runs at once, one core each (default 2)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"committed results (default {DEFAULT_OUT})")
    parser.add_argument("--work", default=DEFAULT_WORK, help=f"runs in progress and logs (default {DEFAULT_WORK})")
    parser.add_argument("--report-only", action="store_true", help="only write the report from --out")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    interrupt_on_sigterm()
    peers = list(GRIDS) if args.peer == "all" else [args.peer]
    out, work = Path(args.out), Path(args.work)
    expected = budget(args.minutes, args.seed)
    record = {"command": shlex.join(["python", "-m", "benchmarks.learning.peer_tuning", *argv]), "budget": expected}
    try:
        if not args.minutes > 0 or args.jobs < 1:
            raise TuningError("--minutes must be positive and --jobs at least 1")
        names = [name for algorithm in peers for name in GRIDS[algorithm]]
        missing = [name for name in names if not check_budget(out, name, expected)]
        if missing and args.report_only:
            raise TuningError(f"no committed run of {', '.join(missing)} in {out}")
        out.mkdir(parents=True, exist_ok=True)

        def learner(name: str) -> Learner:
            command = sb3_command(name, args.minutes, args.seed, work / f"{name}.csv")
            return Learner(name, tuple(command), work / f"{name}.log", args.minutes * 60)

        def finished(item: Learner) -> None:
            atomic_write_bytes(out / f"{item.name}.json", json.dumps(
                {"budget": expected, "command": shlex.join(["python", "-m", *item.command[2:]]),
                 "finished": datetime.datetime.now().isoformat(timespec="seconds")}, indent=2).encode())
            atomic_write_bytes(out / f"{item.name}.csv", (work / f"{item.name}.csv").read_bytes())  # last: done
            print(f"peer_tuning: {item.name} done", file=sys.stderr)

        if missing:
            print(f"peer_tuning: {len(missing)} runs to go ({', '.join(missing)}); logs in {work}", file=sys.stderr)
            run_learners([learner(name) for name in missing], args.jobs, finished)
    except (TuningError, LearnerFailed, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1 if isinstance(error, LearnerFailed) else 2
    except KeyboardInterrupt:
        print("interrupted: the runs in progress stopped; run the same command again to go on", file=sys.stderr)
        return 130
    summary = results(out, [algorithm for algorithm in GRIDS
                            if all(check_budget(out, name, expected) for name in GRIDS[algorithm])])
    text = markdown(summary, record)
    atomic_write_bytes(out / "tuning.md", text.encode())
    atomic_write_bytes(out / "tuning.json", json.dumps({"record": record, "summary": summary}, indent=2).encode())
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
