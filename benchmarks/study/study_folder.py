"""A study's committed results folder, read back: its runs by condition, what is missing, and
what each run scored.

``FOLDER/CONDITION/seedK/`` holds a run's ``metrics.csv``, ``config.yaml`` and ``command.txt``
(``benchmarks.study.committed``); a sweep folder (``OUT``) has the same layout and reads the same.
A run counts only when it is finished (its metrics reach its config's end): the summary never
mixes a run cut short with finished ones. The column names are parameters (``Columns``), so the
summary follows the trainer's metrics table whatever its columns are called.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amtc.envs.rules import has_teachers
from amtc.runs.config import read_config
from amtc.runs.run_dir import CONFIG_FILE, METRICS_FILE
from amtc.runs.sections import Config
from benchmarks.study.committed import Source, read_source
from benchmarks.study.runs import reached_end
from benchmarks.study.stats import read_metrics

_SEED_FOLDER = re.compile(r"^seed(\d+)$")


@dataclass(frozen=True)
class Columns:
    """The metrics columns the summary reads, by the role each plays."""

    test: str = "test_success_rate"
    test_racetrack: str = "test_racetrack_success_rate"
    held_out: str = "success_rate"
    racetrack: str = "racetrack_success_rate"
    hard: str = "hard_success_rate"
    reward: str = "student_reward_last100"
    episodes: str = "episode"
    env_steps: str = "env_steps"
    wall_time: str = "wall_time"


COLUMNS = Columns()
"""The trainer's names (``amtc.runs.run_dir.METRIC_COLUMNS``)."""


@dataclass(frozen=True)
class StudyRun:
    """One committed run: its condition, seed, metrics columns, config and the code it ran."""

    condition: str
    seed: int
    metrics: dict[str, np.ndarray]
    config: Config
    source: Source

    @property
    def teachers(self) -> bool:
        return has_teachers(self.config.game.curriculum)

    def column(self, name: str) -> np.ndarray:
        """A metrics column, all NaN when the run's table has no such column."""
        rows = next(iter(self.metrics.values())).shape
        return self.metrics.get(name, np.full(rows, math.nan))

    def final(self, column: str, axis: str, at: float | None = None, window: int = 1) -> float:
        """The mean of the last ``window`` evaluations of ``column`` at or before ``at`` on the
        ``axis`` column (None: the run's end); NaN when it has none."""
        values, positions = self.column(column), self.column(axis)
        keep = ~np.isnan(values)
        if at is not None:
            keep &= positions <= at
        chosen = values[keep][-window:]
        return float(chosen.mean()) if chosen.size else math.nan

    def mean(self, column: str) -> float:
        """The mean of ``column`` over all of the run's evaluations (NaN when it has none)."""
        values = self.column(column)
        values = values[~np.isnan(values)]
        return float(values.mean()) if values.size else math.nan

    def end(self, axis: str) -> float:
        return float(self.column(axis)[-1])

    def first_reaching(self, column: str, threshold: float, axis: str) -> float:
        """Where on ``axis`` the first evaluation of ``column`` at or above ``threshold`` came;
        inf when none did (later than any that did)."""
        values, positions = self.column(column), self.column(axis)
        reached = np.flatnonzero(values >= threshold)
        return float(positions[reached[0]]) if reached.size else math.inf


@dataclass
class Study:
    """The finished runs of the conditions asked for, and which (condition, seed) are not."""

    runs: dict[str, list[StudyRun]]
    missing: list[tuple[str, int]] = field(default_factory=list)
    unfinished: list[tuple[str, int]] = field(default_factory=list)
    others: list[str] = field(default_factory=list)
    """Folders with runs of conditions that were not asked for."""

    def seeds(self, condition: str) -> list[int]:
        return [run.seed for run in self.runs.get(condition, [])]


def read_run(folder: Path, condition: str, seed: int, columns: Columns) -> StudyRun | None:
    """The run in ``folder``, None when it is not finished (or holds no metrics rows yet)."""
    metrics = read_metrics(folder / METRICS_FILE)
    config = read_config(folder / CONFIG_FILE)
    if not metrics or metrics.get(columns.episodes) is None or metrics[columns.episodes].size == 0:
        return None
    last = (float(metrics[columns.episodes][-1]), float(metrics[columns.env_steps][-1]))
    if not reached_end(config, last):
        return None
    return StudyRun(condition, seed, metrics, config, read_source(folder))


def read_study(folder: str | Path, conditions: Sequence[str], seeds: Sequence[int],
               columns: Columns = COLUMNS) -> Study:
    """The runs of ``conditions`` x ``seeds`` under ``folder`` (other seeds found are read too)."""
    folder = Path(folder)
    study = Study(runs={condition: [] for condition in conditions})
    for condition in conditions:
        found = {int(match.group(1)): path for path in sorted((folder / condition).glob("seed*"))
                 if (match := _SEED_FOLDER.match(path.name)) and (path / METRICS_FILE).is_file()}
        for seed in sorted(set(seeds) | set(found)):
            if seed not in found:
                study.missing.append((condition, seed))
                continue
            run = read_run(found[seed], condition, seed, columns)
            if run is None:
                study.unfinished.append((condition, seed))
            else:
                study.runs[condition].append(run)
    study.others = sorted(path.parent.parent.name for path in folder.glob(f"*/seed*/{METRICS_FILE}")
                          if path.parent.parent.name not in conditions)
    study.others = list(dict.fromkeys(study.others))
    return study
