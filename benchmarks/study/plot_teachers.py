"""What the teachers learn, from a run's ``trials.csv``: where each sets its goals, and how the
student fares on them.

    python -m benchmarks.study.plot_teachers RUN_DIR [--out FILE] [--bin EPISODES]

Reads ``RUN_DIR/trials.csv`` (one row per trial, :mod:`amtc.runs.trial_log`) and
``RUN_DIR/config.yaml``, and writes two figures:

- ``FILE`` (default ``RUN_DIR/teacher_goals.png``): one panel per teacher, each of its goals at
  its position relative to the student's start pose (the car at the origin, facing right: x is
  ahead of it, y to its left), coloured by episode, a dot where the student reached the goal and a
  cross where it missed, with the success radius drawn around the start.
- ``FILE`` with ``_curves`` before its suffix: against episodes, in bins of ``--bin`` episodes
  (default: about 20 bins over the run), each teacher's mean goal distance and the student's
  success rate on that teacher's goals (and both over all teachers, when there are several), and
  the spread of its goals (:mod:`benchmarks.study.spread`: the entropy of their cells over its
  last 100 goals).

In a layout with boxes, a red ring marks each goal that had a box on the straight way from the
start (``goal_blocked``): the layout changes every trial, so no one set of boxes can be drawn in
the start's frame, but which goals lay behind one can.

A run folder keeps its trials.csv, so any run can be drawn during or after training; the
episodes of warm-up (``collector.warmup_episodes``) are played with random actions.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amtc.envs.rules import NO_CURRICULUM, RANDOM_TEACHERS
from amtc.runs.config import read_config
from amtc.runs.run_dir import CONFIG_FILE
from amtc.runs.sections import Config
from benchmarks.study.figures import print_written
from benchmarks.study.spread import WINDOW, window_curve
from benchmarks.study.trials_file import read_trials

DEFAULT_FILE = "teacher_goals.png"
CURVES_SUFFIX = "_curves"
BINS = 20
"""About how many bins of episodes the curves have by default."""


@dataclass(frozen=True)
class Curve:
    """One teacher's (or all teachers') binned curves: bin centres (episodes), the mean goal
    distance (m) and the student's success rate on those goals, and the trials in each bin."""

    episode: np.ndarray
    goal_distance: np.ndarray
    success: np.ndarray
    trials: np.ndarray


def default_bin(trials: dict[str, np.ndarray]) -> int:
    """Episodes per bin: about :data:`BINS` bins over the run, at least one episode each."""
    return max(1, math.ceil(trials["episode"].max() / BINS))


def binned(trials: dict[str, np.ndarray], bin_episodes: int, teacher: int | None = None) -> Curve:
    """The curves of ``teacher`` (None: every teacher) in bins of ``bin_episodes`` episodes
    (1 to ``bin_episodes``, then the next ...); bins without its trials are left out."""
    if bin_episodes < 1:
        raise ValueError(f"bin_episodes must be at least 1, got {bin_episodes}")
    mine = np.ones(trials["episode"].shape, bool) if teacher is None else trials["teacher"] == teacher
    bins = (trials["episode"][mine].astype(int) - 1) // bin_episodes
    found = np.unique(bins)
    counts = np.array([np.sum(bins == b) for b in found])

    def mean(column: str) -> np.ndarray:
        return np.array([trials[column][mine][bins == b].mean() for b in found])

    centre = found * bin_episodes + (bin_episodes + 1) / 2
    return Curve(centre, mean("goal_distance"), mean("success"), counts)


def _teacher_names(config: Config) -> list[str]:
    if config.game.curriculum == NO_CURRICULUM:
        return ["random goals (no teachers)"]
    kind = "random teacher" if config.game.curriculum == RANDOM_TEACHERS else "teacher"
    return [f"{kind} {k}" for k in range(config.game.n_teachers)]


def draw_goals(trials: dict[str, np.ndarray], config: Config, path: Path) -> Path:
    """One panel per teacher of its goals relative to the start pose (see the module)."""
    names = _teacher_names(config)
    columns = min(len(names), 4)
    rows = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns + 1.2, 4.2 * rows + 0.6), squeeze=False,
                             sharex=True, sharey=True, layout="constrained")
    last = trials["episode"].max()
    norm = plt.Normalize(1, max(last, 2))
    reach = float(np.abs(np.concatenate([trials["goal_x"], trials["goal_y"]])).max()) * 1.05 + 0.5
    scatter = None
    for k, ax in enumerate(axes.flat):
        if k >= len(names):
            ax.axis("off")
            continue
        mine = trials["teacher"] == k
        hit = mine & (trials["success"] == 1)
        miss = mine & (trials["success"] == 0)
        scatter = ax.scatter(trials["goal_x"][hit], trials["goal_y"][hit], c=trials["episode"][hit], cmap="viridis",
                             norm=norm, s=12, marker="o", linewidths=0)
        ax.scatter(trials["goal_x"][miss], trials["goal_y"][miss], c=trials["episode"][miss], cmap="viridis",
                   norm=norm, s=16, marker="x", linewidths=0.8)
        blocked = mine & (trials.get("goal_blocked", np.zeros_like(trials["success"])) == 1)
        if blocked.any():
            ax.scatter(trials["goal_x"][blocked], trials["goal_y"][blocked], s=46, facecolors="none",
                       edgecolors="tab:red", linewidths=0.6)
        ax.add_patch(plt.Circle((0, 0), config.game.success_radius, fill=False, color="grey", linestyle=":"))
        ax.plot([0], [0], marker=">", color="black", markersize=8)
        behind = f", {blocked.sum() / mine.sum():.0%} behind a box" if blocked.any() else ""
        ax.set_title(f"{names[k]}: {int(mine.sum())} goals, {trials['success'][mine].mean():.0%} reached{behind}"
                     if mine.any() else f"{names[k]}: no goals", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("ahead of the car at the start (m)")
    for ax in axes[:, 0]:
        ax.set_ylabel("left of the car at the start (m)")
    ringed = "goal_blocked" in trials and bool(np.nansum(trials["goal_blocked"]))
    legend = "dot: the student reached it, cross: missed" + ("; red ring: a box stood on the straight way to it"
                                                             if ringed else "")
    fig.suptitle(f"Goals relative to the start pose\n({legend})", fontsize=11)
    fig.colorbar(scatter, ax=axes, label="episode", shrink=0.8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def draw_curves(trials: dict[str, np.ndarray], config: Config, bin_episodes: int, path: Path) -> Path:
    """Each teacher's mean goal distance and the student's success on its goals, by episode bin."""
    names = _teacher_names(config)
    curves = [(name, binned(trials, bin_episodes, k), {}) for k, name in enumerate(names)]
    if len(names) > 1:
        curves.append(("all teachers", binned(trials, bin_episodes), {"color": "black", "linestyle": "--"}))
    fig, (distance, success, spread) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for k, (name, curve, style) in enumerate(curves):
        distance.plot(curve.episode, curve.goal_distance, marker=".", label=name, **style)
        success.plot(curve.episode, curve.success, marker=".", label=name, **style)
        windows = window_curve(trials, k if k < len(names) else None, WINDOW, step=WINDOW // 4)
        spread.plot(windows["episode"], windows["entropy"], marker=".", label=name, **style)
    distance.set_ylabel("mean goal distance (m)")
    success.set_ylabel("student's success on the goals")
    success.set_ylim(-0.02, 1.02)
    spread.set_ylabel(f"spread of the last {WINDOW} goals (bits)")
    spread.set_xlabel(f"episode (bins of {bin_episodes}; spread: at each window's last goal)")
    distance.set_title("The teachers' goals over training", fontsize=11)
    for ax in (distance, success, spread):
        ax.grid(alpha=0.3)
    distance.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def curves_path(path: Path) -> Path:
    """Where the curves go beside the goals' figure ``path``."""
    return path.with_name(f"{path.stem}{CURVES_SUFFIX}{path.suffix}")


def plot_teachers(run_dir: str | Path, out: str | Path | None = None, bin_episodes: int | None = None
                  ) -> list[Path]:
    """Both figures of ``run_dir`` (see the module); returns their paths."""
    run_dir = Path(run_dir)
    trials = read_trials(run_dir)
    config = read_config(run_dir / CONFIG_FILE)
    path = run_dir / DEFAULT_FILE if out is None else Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    bin_episodes = default_bin(trials) if bin_episodes is None else bin_episodes
    return [draw_goals(trials, config, path), draw_curves(trials, config, bin_episodes, curves_path(path))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study.plot_teachers", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", help="a run folder written by python -m amtc.train")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help=f"the goals' figure (default: RUN_DIR/{DEFAULT_FILE}); the curves go beside it")
    parser.add_argument("--bin", type=int, default=None, metavar="EPISODES",
                        help=f"episodes per bin of the curves (default: about {BINS} bins)")
    args = parser.parse_args(argv)
    if args.bin is not None and args.bin < 1:
        parser.error(f"--bin must be at least 1, got {args.bin}")
    return print_written(lambda: plot_teachers(args.run_dir, args.out, args.bin), (FileNotFoundError, ValueError))


if __name__ == "__main__":
    sys.exit(main())
