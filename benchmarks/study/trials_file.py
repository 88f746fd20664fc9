"""A run's ``trials.csv`` as arrays, for the figures and tables drawn from it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from amtc.runs.run_dir import TRIALS_FILE


def read_trials(run_dir: str | Path) -> dict[str, np.ndarray]:
    """The columns of a run's trials.csv as float arrays, an empty cell as NaN; ``FileNotFoundError``
    (or ``ValueError`` for a file without a finished episode) says what is missing."""
    path = Path(run_dir) / TRIALS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a run folder of an amtc that writes it?")
    with open(path, newline="", encoding="utf-8") as file:
        rows = [row for row in csv.DictReader(file) if None not in row.values()]  # a torn last line
    if not rows:
        raise ValueError(f"{path} holds no trial yet: no episode has finished")
    return {column: np.array([math.nan if row[column] == "" else float(row[column]) for row in rows])
            for column in rows[0]}
