"""The study's figures: aggregate learning curves (IQM over seeds with a 95% band) against
episodes and against env steps, one figure with every condition, one per claim, and the
student's adversarial reward against episodes (the paper's Figure 4).

Each run is held step-wise at its last evaluation on a common grid that runs from the point where
every run of the condition has been evaluated to where its shortest run ends
(``benchmarks.study.stats.step_interpolate``), so a curve never extrapolates a run; the band is
rliable's stratified bootstrap at each grid point (``benchmarks.study.intervals.band``).
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from benchmarks.study.claims import REWARD, Claim
from benchmarks.study.evidence import AXES, ENV_STEPS, EPISODES, axis_column
from benchmarks.study.intervals import CONFIDENCE, SEED, band
from benchmarks.study.stats import step_interpolate
from benchmarks.study.study_folder import COLUMNS, Columns, Study

GRID_POINTS = 100
CURVE_RESAMPLES = 2000
"""Resamples of a band: it is drawn, not read off, and a summary draws a few hundred."""
ALL_CONDITIONS_FILE = "curves_all_conditions.png"
REWARD_FILE = "fig4_student_reward.png"
LABELS = {"test": "success, test goals", "test_racetrack": "success, test racetrack",
          "held_out": "success, held-out goals", "racetrack": "success, held-out racetrack",
          REWARD: "student reward, mean of last 100 trials"}
AXIS_LABELS = {EPISODES: "episodes", ENV_STEPS: "environment steps (teachers' and student's)"}
ALL_MEASURES = ("test", "test_racetrack", "held_out")


def claim_file(claim: Claim) -> str:
    return f"curves_{claim.key}.png"


class Curves:
    """The IQM curve of each (condition, measure, axis), computed once per summary."""

    def __init__(self, study: Study, columns: Columns = COLUMNS, *, points: int = GRID_POINTS,
                 resamples: int = CURVE_RESAMPLES, seed: int = SEED):
        self.study, self.columns, self.points, self.resamples, self.seed = study, columns, points, resamples, seed
        self._cache: dict[tuple[str, str, str], tuple[np.ndarray, ...] | None] = {}

    def get(self, condition: str, measure: str, axis: str) -> tuple[np.ndarray, ...] | None:
        """(grid, IQM, low, high), or None when no run of the condition has the measure."""
        key = (condition, measure, axis)
        if key not in self._cache:
            self._cache[key] = self._compute(condition, measure, axis)
        return self._cache[key]

    def _compute(self, condition: str, measure: str, axis: str) -> tuple[np.ndarray, ...] | None:
        column = self.columns.reward if measure == REWARD else getattr(self.columns, measure)
        series = []
        for run in self.study.runs.get(condition, []):
            x, y = run.column(axis_column(axis, self.columns)), run.column(column)
            keep = ~(np.isnan(x) | np.isnan(y))
            if keep.any():
                series.append((x[keep], y[keep]))
        if not series:
            return None
        start, end = max(x[0] for x, _ in series), min(x[-1] for x, _ in series)
        grid = np.linspace(start, end, self.points) if end > start else np.array([start])
        values = [step_interpolate(x, y, grid) for x, y in series]
        return (grid, *band(values, "iqm", resamples=self.resamples, seed=self.seed))


def draw_bands(ax, bands: Sequence[tuple[str, tuple, tuple[np.ndarray, ...]]], empty: str) -> None:
    """Each (label, colour, (grid, value, low, high)) as a step line with its band, and a legend;
    the note ``empty`` when there is none."""
    for label, colour, (grid, value, low, high) in bands:
        ax.plot(grid, value, color=colour, label=label, drawstyle="steps-post")
        ax.fill_between(grid, low, high, color=colour, alpha=0.2, linewidth=0, step="post")
    if bands:
        ax.legend(loc="best", fontsize=7)
    else:
        ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes)


def _panel(ax, curves: Curves, conditions: Sequence[str], measure: str, axis: str, colours: dict) -> None:
    bands = [(f"{name} (n={len(curves.study.runs[name])})", colours[name], curves.get(name, measure, axis))
             for name in conditions]
    draw_bands(ax, [band for band in bands if band[2] is not None], "no finished runs with this metric")
    ax.set_xlabel(AXIS_LABELS[axis])
    ax.set_ylabel(LABELS[measure])
    if measure != REWARD:
        ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)


def draw(path: Path, curves: Curves, conditions: Sequence[str], measures: Sequence[str], axes: Sequence[str],
         title: str, colours: dict) -> Path:
    """One PNG: a row per measure, a column per axis, an IQM line and band per condition."""
    fig, grid = plt.subplots(len(measures), len(axes), figsize=(6 * len(axes), 3.6 * len(measures)),
                             squeeze=False)
    for row, measure in enumerate(measures):
        for col, axis in enumerate(axes):
            _panel(grid[row][col], curves, conditions, measure, axis, colours)
    heading = textwrap.fill(title, 55 * len(axes))
    fig.suptitle(f"{heading}\nIQM over seeds, {CONFIDENCE:.0%} stratified-bootstrap band", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def colour_map(conditions: Sequence[str]) -> dict[str, tuple]:
    palette = plt.get_cmap("tab10").colors
    return {name: palette[i % len(palette)] for i, name in enumerate(conditions)}


def draw_all(folder: Path, curves: Curves, conditions: Sequence[str], claims: Sequence[Claim]) -> list[Path]:
    """Every figure of the summary, into ``folder``; returns their paths."""
    colours = colour_map(conditions)
    written = [draw(folder / ALL_CONDITIONS_FILE, curves, conditions, ALL_MEASURES, AXES,
                    "Every condition", colours),
               draw(folder / REWARD_FILE, curves, conditions, (REWARD,), (EPISODES,),
                    "The student's adversarial reward (the paper's Figure 4)", colours)]
    for claim in claims:
        names = [name for name in conditions if name in claim.conditions]
        axes = (EPISODES,) if claim.measures == (REWARD,) else AXES
        written.append(draw(folder / claim_file(claim), curves, names, claim.measures, axes,
                            f"{claim.key}: {claim.statement}", colours))
    return written


def print_written(write: Callable[[], Sequence[Path]], errors: tuple[type[BaseException], ...]) -> int:
    """A command's ending: the files ``write()`` wrote, one a line (exit 0), or ``error: ...`` (exit 2)."""
    try:
        written = write()
    except errors as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0
