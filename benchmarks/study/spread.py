"""How widely teachers spread their goals: the entropy of goal positions relative to the start.

    python -m benchmarks.study.spread [FOLDER] [--base cpu-random] [--conditions 1x4 2x2 4x1] [--out DIR]

Why: the paper's case for more teachers is that they set more varied goals. A teacher's *spread* is
the entropy (bits) of where its goals fall on a grid of :data:`CELL` m cells in the frame of the
student's start pose (``trials.csv``'s ``goal_x``, ``goal_y``), over a window of its last
:data:`WINDOW` goals. Entropy grows with the number of goals it is estimated from, so every figure
is taken over windows of the same count: a teacher of ``1x4`` sets four goals an episode and one of
``4x1`` one, so at equal episodes the second's window reaches further back. 0 bits is every goal in
one cell; log2(WINDOW) (6.6 bits) is every goal in a cell of its own. ``goal_blocked`` (a box on
the straight way from the start, in the random layout) is reported as a share of the same window.

Reads each committed run's ``trials.csv`` under ``FOLDER/CONDITION/seedK/`` and writes
``spread.md`` (per condition: the final spread of each teacher and of all its teachers' goals
pooled over the run's last windows, the share of goals behind a box, medians over seeds) and
``spread.png`` (the pooled spread against episodes, the median over seeds) to ``--out``
(default: FOLDER).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from statistics import median

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amtc.runs.files import atomic_write_bytes
from benchmarks.study.conditions import DEFAULT_BASE, base_conditions, study_results
from benchmarks.study.figures import print_written
from benchmarks.study.runs import REPO
from benchmarks.study.trials_file import read_trials

CELL = 1.0
"""Side of a grid cell (m)."""
WINDOW = 100
"""Goals per window."""
EXTENT = 22.0
"""Goals lie within the arena, so within 22 m of any start along each axis."""
SPREAD_FILE, FIGURE_FILE = "spread.md", "spread.png"


def goal_entropy(x: np.ndarray, y: np.ndarray, cell: float = CELL) -> float:
    """Entropy (bits) of the goals' cells on a grid of ``cell`` m, from their counts."""
    if len(x) == 0:
        return math.nan
    cells = np.floor(np.stack([x, y], axis=1) / cell).astype(np.int64)
    _, counts = np.unique(cells, axis=0, return_counts=True)
    share = counts / counts.sum()
    return float(-(share * np.log2(share)).sum()) + 0.0  # + 0.0: one cell is 0 bits, not -0


def window_curve(trials: dict[str, np.ndarray], teacher: int | None = None, window: int = WINDOW,
                 step: int | None = None) -> dict[str, np.ndarray]:
    """``teacher``'s (None: all its teachers pooled) spread over each run of ``window`` goals, in
    trial order, every ``step`` goals (default: ``window``): the episode of each window's last goal,
    its entropy, and the share of its goals that were behind a box (NaN without that column)."""
    mine = np.ones(trials["episode"].shape, bool) if teacher is None else trials["teacher"] == teacher
    x, y, episodes = trials["goal_x"][mine], trials["goal_y"][mine], trials["episode"][mine]
    blocked = trials["goal_blocked"][mine] if "goal_blocked" in trials else np.full(len(x), math.nan)
    ends = range(window, len(x) + 1, step or window)
    return {"episode": np.array([episodes[end - 1] for end in ends]),
            "entropy": np.array([goal_entropy(x[end - window:end], y[end - window:end]) for end in ends]),
            "blocked": np.array([np.nanmean(blocked[end - window:end]) if not np.isnan(blocked[end - window:end]).all()
                                 else math.nan for end in ends])}


def run_spread(trials: dict[str, np.ndarray], teachers: int, window: int = WINDOW) -> dict:
    """One run's final figures: each teacher's and the pooled spread of its last window of goals."""
    final = {}
    for name, teacher in [*((f"teacher {k}", k) for k in range(teachers)), ("pooled", None)]:
        curve = window_curve(trials, teacher, window)
        final[name] = {"entropy": float(curve["entropy"][-1]) if len(curve["entropy"]) else math.nan,
                       "blocked": float(curve["blocked"][-1]) if len(curve["blocked"]) else math.nan}
    return final


def _runs(folder: Path, condition: str) -> list[Path]:
    return sorted(path for path in (folder / condition).glob("seed*") if (path / "trials.csv").is_file())


def _fmt(value: float, digits: int = 2) -> str:
    return "-" if math.isnan(value) else f"{value:.{digits}f}"


def write_spread(folder: Path, conditions: Sequence[str], out: Path) -> list[Path]:
    from amtc.runs.config import read_config

    lines = ["# How widely the teachers spread their goals", "",
             f"Entropy (bits) of the goals' {CELL:g} m cells relative to the start pose, over each teacher's last "
             f"{WINDOW} goals (`python -m benchmarks.study.spread`); 'pooled' takes all a condition's teachers' goals "
             f"together. Behind a box: the share of those goals with a box on the straight way from the start. "
             f"Medians over seeds; the most a window can show is log2({WINDOW}) = {math.log2(WINDOW):.1f} bits.", "",
             "| condition | seeds | each teacher's spread (bits) | pooled spread (bits) | behind a box (pooled) |",
             "|---|---|---|---|---|"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for condition in conditions:
        runs = _runs(folder, condition)
        if not runs:
            continue
        finals, curves = [], []
        for run in runs:
            trials = read_trials(run)
            teachers = read_config(run / "config.yaml").game.n_teachers
            finals.append(run_spread(trials, teachers))
            curves.append(window_curve(trials, None, WINDOW, step=WINDOW // 4))
        names = [name for name in finals[0] if name != "pooled"]
        each = ", ".join(_fmt(median(final[name]["entropy"] for final in finals)) for name in names)
        pooled = median(final["pooled"]["entropy"] for final in finals)
        blocked = [final["pooled"]["blocked"] for final in finals]
        shown_blocked = "-" if any(math.isnan(b) for b in blocked) else _fmt(median(blocked))
        lines.append(f"| {condition} | {len(runs)} | {each} | {_fmt(pooled)} | {shown_blocked} |")
        length = min(len(curve["episode"]) for curve in curves)
        if length:
            ax.plot(curves[0]["episode"][:length], np.median([curve["entropy"][:length] for curve in curves], axis=0),
                    marker=".", label=condition)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"pooled spread over {WINDOW} goals (bits)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / FIGURE_FILE, dpi=120)
    plt.close(fig)
    lines += ["", f"![pooled spread against episodes]({FIGURE_FILE})", ""]
    atomic_write_bytes(out / SPREAD_FILE, "\n".join(lines).encode("utf-8"))
    return [out / SPREAD_FILE, out / FIGURE_FILE]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study.spread", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", default=None, help="the study's committed runs (default: the base's)")
    parser.add_argument("--base", default=DEFAULT_BASE)
    parser.add_argument("--conditions", nargs="+", default=None,
                        help="conditions with teachers (default: the base's study's 1x4 2x2 4x1)")
    parser.add_argument("--out", default=None, help="where spread.md and spread.png go (default: FOLDER)")
    args = parser.parse_args(argv)
    folder = Path(args.folder) if args.folder else REPO / study_results(args.base)
    conditions = args.conditions or [name for name in base_conditions(args.base) if name in ("1x4", "2x2", "4x1")]
    return print_written(lambda: write_spread(folder, conditions, Path(args.out) if args.out else folder),
                         (FileNotFoundError, ValueError))


if __name__ == "__main__":
    sys.exit(main())
