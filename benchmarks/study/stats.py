"""A sweep's metrics tables and step-wise curves (``benchmarks.study.intervals`` has the intervals).

Why step-wise curves: runs are evaluated every ``eval.every_episodes`` episodes, and an episode's
length in env steps varies, so runs have rows at different env steps. To compare or aggregate
over seeds, each run is put on a common grid by holding its last evaluated value (what the
student was known to achieve at that point), never by inventing values between evaluations.

This module imports no statistics package, so the sweep (which reads metrics tables) runs on the
core install; the intervals need the ``[bench]`` extra (rliable).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np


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
