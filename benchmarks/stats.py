"""Statistics over seeds for the sweep: metrics tables, step-wise curves, bootstrap intervals.

Why a bootstrap: a condition has 5-7 seeds, too few to trust a normal approximation of the mean,
and success rates are bounded; the percentile bootstrap of the mean needs no such assumption.
Why step-wise curves: runs are evaluated every ``eval.every_episodes`` episodes, and an episode's
length in env steps varies, so runs have rows at different env steps. To average over seeds,
each run is put on a common env-step grid by holding its last evaluated value (what the student
was known to achieve at that point), never by inventing values between evaluations.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RESAMPLES = 10_000
SEED = 0
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """A mean over seeds with its bootstrap confidence interval; ``n`` counts the values used."""

    mean: float
    low: float
    high: float
    n: int

    def overlaps(self, other: Estimate) -> bool:
        """Whether the two intervals share a point (an empty estimate overlaps nothing)."""
        if self.n == 0 or other.n == 0:
            return False
        return self.low <= other.high and other.low <= self.high


def bootstrap_ci(values, *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                 seed: int = SEED) -> Estimate:
    """Mean and percentile-bootstrap CI of the mean; NaNs are dropped.

    No values give NaNs and ``n == 0``; one value gives a zero-width interval at that value.
    The same ``seed`` gives the same interval.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")
    data = np.asarray(values, dtype=float).ravel()
    data = data[~np.isnan(data)]
    n = data.size
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    mean = float(data.mean())
    if n == 1:
        return Estimate(mean, mean, mean, 1)
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail])
    return Estimate(mean, float(low), float(high), n)


def bootstrap_band(curves, *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                   seed: int = SEED) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, low and high over runs at every grid point of ``curves`` (runs x grid points)."""
    curves = np.atleast_2d(np.asarray(curves, dtype=float))
    estimates = [bootstrap_ci(curves[:, j], confidence=confidence, resamples=resamples, seed=seed)
                 for j in range(curves.shape[1])]
    return (np.array([e.mean for e in estimates]), np.array([e.low for e in estimates]),
            np.array([e.high for e in estimates]))


def step_interpolate(x, y, grid) -> np.ndarray:
    """The value of ``y`` last evaluated at or before each grid point: NaN before the first
    evaluation, the last value after the last one. Points where ``x`` or ``y`` is NaN are
    skipped (an evaluation that did not measure this column)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    grid = np.asarray(grid, dtype=float)
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    if x.size == 0:
        return np.full(grid.shape, np.nan)
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    index = np.searchsorted(x, grid, side="right") - 1
    return np.where(index >= 0, y[np.clip(index, 0, None)], np.nan)


def read_metrics(path: str | Path) -> dict[str, np.ndarray]:
    """A run's ``metrics.csv`` as float columns, empty cells as NaN. A torn (unterminated) last
    line, which a run killed mid-write can leave, is ignored; no rows give empty columns. A file
    that is not such a table raises ``ValueError`` naming it."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not a text (UTF-8) metrics table ({error})") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    lines = list(csv.reader(io.StringIO(text)))
    if not lines:
        return {}
    header, rows = lines[0], lines[1:]
    values = []
    for number, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}, line {number}: {len(row)} cells, expected {len(header)}")
        try:
            values.append([float(cell) if cell != "" else math.nan for cell in row])
        except ValueError:
            raise ValueError(f"{path}, line {number}: a cell is not a number") from None
    return {name: np.array([row[i] for row in values], dtype=float) for i, name in enumerate(header)}
