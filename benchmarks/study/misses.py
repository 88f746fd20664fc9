"""Why the student misses: its last evaluation's misses, broken down, from ``final_attempts.csv``.

    python -m benchmarks.study.misses [FOLDER] [--base cpu-random] [--conditions ...] [--set test] [--out DIR]

Each miss of a run's last evaluation (:mod:`amtc.experiment.final_attempts`) falls under one
*where* and one *how*:

- where the goal lay, seen from the start pose: **behind a box** (a box on the straight way to
  it), else **behind the car** (more than 90 degrees off the heading), else **ahead, in the open**;
- how the attempt ended: **collision** (the car touched a wall or a box) or **time-out** (it ran
  out of steps without touching one).

For each condition (its committed runs pooled: every seed's attempts on the set), the table gives
the attempts and successes in each *where*, and its misses under each *where* x *how*; the best and
the worst condition (by success on the set) are marked. Writes ``misses.md`` to ``--out``
(default: FOLDER).
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from amtc.experiment.builders import EVAL_SET_TITLES
from amtc.runs.files import atomic_write_bytes
from amtc.runs.run_dir import FINAL_ATTEMPTS_FILE
from benchmarks.study.conditions import DEFAULT_BASE, base_conditions, study_results
from benchmarks.study.runs import REPO

WHERE = ("behind a box", "behind the car", "ahead, in the open")
HOW = ("collision", "time-out")
MISSES_FILE = "misses.md"


def where(row: dict) -> str:
    if row["goal_blocked"] == "1":
        return WHERE[0]
    return WHERE[1] if abs(float(row["goal_bearing"])) > 90.0 else WHERE[2]


def how(row: dict) -> str:
    return HOW[0] if row["collided"] == "1" else HOW[1]


def read_attempts(folder: Path, condition: str, set_name: str) -> tuple[list[dict], int]:
    """Every committed run's attempts of ``set_name``, pooled, and the number of runs read."""
    rows, runs = [], 0
    for path in sorted((folder / condition).glob(f"seed*/{FINAL_ATTEMPTS_FILE}")):
        with open(path, newline="", encoding="utf-8") as file:
            rows += [row for row in csv.DictReader(file) if row["set"] == set_name]
        runs += 1
    return rows, runs


def breakdown(rows: Sequence[dict]) -> dict:
    """Attempts and successes by *where*, misses by *where* x *how*."""
    attempts = Counter(where(row) for row in rows)
    hits = Counter(where(row) for row in rows if row["success"] == "1")
    misses = Counter((where(row), how(row)) for row in rows if row["success"] != "1")
    return {"attempts": attempts, "hits": hits, "misses": misses, "success": sum(hits.values()) / max(len(rows), 1),
            "total": len(rows)}


def markdown(parts: dict[str, tuple[dict, int]], set_name: str) -> str:
    ranked = sorted(parts, key=lambda name: parts[name][0]["success"])
    marks = {ranked[-1]: " (best)", ranked[0]: " (worst)"} if len(ranked) > 1 else {}
    lines = [f"# Why the student misses: the {EVAL_SET_TITLES.get(set_name, set_name)} set", "",
             "Every committed run's last evaluation (`final_attempts.csv`), the runs of a condition pooled "
             "(`python -m benchmarks.study.misses`). Where: behind a box (a box on the straight way from the start), "
             "else behind the car (over 90 degrees off its heading), else ahead in the open. How: collision (the car "
             "touched a wall or a box) or time-out.", "",
             "| condition | runs | attempts | success | " + " | ".join(f"{w}: reached / attempts" for w in WHERE)
             + " | " + " | ".join(f"missed {w}, {h}" for w in WHERE for h in HOW) + " |",
             "|---|---|---|---|" + "---|" * (len(WHERE) + len(WHERE) * len(HOW))]
    for name, (part, runs) in parts.items():
        cells = [f"{part['hits'][w]} / {part['attempts'][w]}" for w in WHERE]
        cells += [str(part["misses"][(w, h)]) for w in WHERE for h in HOW]
        lines.append(f"| {name}{marks.get(name, '')} | {runs} | {part['total']} | {part['success']:.2f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study.misses", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", default=None, help="the study's committed runs (default: the base's)")
    parser.add_argument("--base", default=DEFAULT_BASE)
    parser.add_argument("--conditions", nargs="+", default=None, help="conditions (default: the base's study's)")
    parser.add_argument("--set", default="test", choices=tuple(EVAL_SET_TITLES),
                        help="the evaluation set (default: test)")
    parser.add_argument("--out", default=None, help="where misses.md goes (default: FOLDER)")
    args = parser.parse_args(argv)
    folder = Path(args.folder) if args.folder else REPO / study_results(args.base)
    parts = {}
    for condition in args.conditions or base_conditions(args.base):
        rows, runs = read_attempts(folder, condition, args.set)
        if rows:
            parts[condition] = (breakdown(rows), runs)
    if not parts:
        print(f"error: no {FINAL_ATTEMPTS_FILE} with {args.set} attempts under {folder}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else folder
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(parts, args.set)
    atomic_write_bytes(out / MISSES_FILE, text.encode("utf-8"))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
