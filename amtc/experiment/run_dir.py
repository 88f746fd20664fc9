"""The run directory: the saved config, checkpoints, TensorBoard logs and the metrics table.

Layout of a run folder::

    config.yaml      the resolved config (written once, atomically, at creation)
    metrics.csv      one row per evaluation, fixed columns (see ``metric_columns``)
    checkpoints/     episode_00000010.pt, ... written with ``atomic_torch_save``
    tensorboard/     event files

A folder holding ``config.yaml`` or ``metrics.csv`` is a run and is never overwritten: resume it
(``RunDir.open``) or pick another folder. Every write that a crash could tear is atomic (a temp
file in the same folder, fsync, ``os.replace``) or an fsync'd append of one whole row.
"""

from __future__ import annotations

import csv
import io
import logging
import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence


from amtc.experiment.config import Config, read_config, save_config
from amtc.experiment.files import atomic_write_bytes

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.yaml"
METRICS_FILE = "metrics.csv"
CHECKPOINT_DIR = "checkpoints"
TENSORBOARD_DIR = "tensorboard"

METRIC_COLUMNS: tuple[str, ...] = (
    "episode",
    "env_steps",
    "teacher_env_steps",
    "student_env_steps",
    "gradient_steps",
    "wall_time",
    "success_rate",
    "racetrack_success_rate",
    "final_distance",
    "racetrack_final_distance",
    "steps_to_goal",
    "student_reward_last100",
    "teacher_reward_last100",
    "goal_distance",
    "loss_student_actor",
    "loss_student_critic",
    "loss_bc",
    "loss_teacher_actor",
    "loss_teacher_critic",
)
"""Columns of every run's metrics table; ``metric_columns`` adds one per teacher.
``teacher_reward_last100`` is the mean over teachers; ``goal_distance`` the mean distance of the
goals from the start."""

_CHECKPOINT_NAME = re.compile(r"^episode_(\d+)\.pt$")


def metric_columns(n_teachers: int) -> list[str]:
    """The metrics columns of a run: ``METRIC_COLUMNS`` with ``teacher_{i}_reward_last100`` for
    each teacher placed after ``teacher_reward_last100``."""
    if n_teachers < 0:
        raise ValueError(f"n_teachers must be >= 0, got {n_teachers}")
    columns = list(METRIC_COLUMNS)
    at = columns.index("teacher_reward_last100") + 1
    columns[at:at] = [f"teacher_{i}_reward_last100" for i in range(n_teachers)]
    return columns


def _cell(key: str, value: Any) -> str:
    if value is None:
        return ""
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"metric {key!r} must be a number or None, got {value!r} ({type(value).__name__})")
    return repr(value) if isinstance(value, float) else str(value)


def _parse(text: str) -> int | float | None:
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        return float(text)


class MetricsWriter:
    """Append-only CSV of evaluation rows with a fixed column list.

    The header is written once, when the file is new; reopening checks it. Each ``append``
    writes one whole row, flushed and fsync'd, so a crash loses at most the row being written
    (a torn last line is ignored on reading and dropped by ``truncate_after``).
    """

    def __init__(self, path: str | Path, columns: Sequence[str]):
        self.path = Path(path)
        self.columns = list(columns)
        if len(set(self.columns)) != len(self.columns) or "episode" not in self.columns:
            raise ValueError(f"metrics columns must be unique and include 'episode', got {self.columns}")
        if self.path.is_file() and self.path.stat().st_size > 0:
            header = self._read_lines()[0]
            if header != self.columns:
                missing = [c for c in self.columns if c not in header]
                extra = [c for c in header if c not in self.columns]
                raise ValueError(
                    f"{self.path} has other columns than this run expects: "
                    f"missing {missing}, unexpected {extra}"
                )
        else:
            atomic_write_bytes(self.path, self._format([self.columns]))

    @staticmethod
    def _format(rows: Iterable[Sequence[str]]) -> bytes:
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerows(rows)
        return out.getvalue().encode("utf-8")

    def _read_lines(self) -> list[list[str]]:
        """Header and complete rows as strings; a torn (unterminated) last line is skipped."""
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            logger.warning("%s: ignoring a torn last line %r", self.path, text[text.rfind("\n") + 1 :])
            text = text[: text.rfind("\n") + 1]
        lines = list(csv.reader(io.StringIO(text)))
        if not lines:
            raise ValueError(f"{self.path} has no header line")
        for number, line in enumerate(lines[1:], start=2):
            if len(line) != len(lines[0]):
                raise ValueError(f"{self.path}, line {number}: {len(line)} cells, expected {len(lines[0])}")
        return lines

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row: exactly the columns as keys; a None value leaves the cell empty."""
        unknown = [k for k in row if k not in self.columns]
        missing = [c for c in self.columns if c not in row]
        if unknown or missing:
            raise ValueError(f"metrics row for {self.path}: unknown keys {unknown}, missing keys {missing}")
        if isinstance(row["episode"], bool) or not isinstance(row["episode"], int):
            raise ValueError(f"metrics row for {self.path}: episode must be an integer, got {row['episode']!r}")
        data = self._format([[_cell(c, row[c]) for c in self.columns]])
        with open(self.path, "ab") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    def rows(self) -> list[dict[str, int | float | None]]:
        """The rows written so far, cells parsed as int, float or None (empty)."""
        header, *lines = self._read_lines()
        return [{k: _parse(v) for k, v in zip(header, line)} for line in lines]

    def truncate_after(self, episode: int) -> None:
        """Drop the rows with ``episode`` greater than the given one (rows written after the
        checkpoint a run resumes from), atomically."""
        header, *lines = self._read_lines()
        at = header.index("episode")
        kept = [line for line in lines if _parse(line[at]) <= episode]
        atomic_write_bytes(self.path, self._format([header, *kept]))

    def last_episode(self) -> int | None:
        """Episode of the last row, or None when there is none."""
        rows = self.rows()
        return None if not rows else rows[-1]["episode"]


class RunDir:
    """One run's folder. Build it with ``create`` (a new run) or ``open`` (resume, evaluate)."""

    def __init__(self, path: Path, config: Config):
        self.path = path
        self.config = config
        self.checkpoints.mkdir(exist_ok=True)
        self.tensorboard.mkdir(exist_ok=True)
        self.metrics = MetricsWriter(self.metrics_path, metric_columns(config.game.n_teachers))

    @property
    def config_path(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def metrics_path(self) -> Path:
        return self.path / METRICS_FILE

    @property
    def checkpoints(self) -> Path:
        return self.path / CHECKPOINT_DIR

    @property
    def tensorboard(self) -> Path:
        return self.path / TENSORBOARD_DIR

    @classmethod
    def create(cls, path: str | Path, config: Config) -> "RunDir":
        """Make a new run folder and save ``config`` in it; refuse a folder that holds a run."""
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise FileExistsError(f"{path} exists and is not a folder; pick another --out")
        held = [name for name in (CONFIG_FILE, METRICS_FILE) if (path / name).exists()]
        if held:
            raise FileExistsError(
                f"{path} already holds a run ({', '.join(held)}); use --resume to continue it "
                f"or another --out for a new run"
            )
        path.mkdir(parents=True, exist_ok=True)
        save_config(config, path / CONFIG_FILE)
        return cls(path, config)

    @classmethod
    def open(cls, path: str | Path) -> "RunDir":
        """Open an existing run folder with the config saved in it."""
        path = Path(path)
        if not path.is_dir():
            raise FileNotFoundError(f"run folder not found: {path}")
        if not (path / CONFIG_FILE).is_file():
            raise FileNotFoundError(f"{path} is not a run folder: {CONFIG_FILE} is missing")
        return cls(path, read_config(path / CONFIG_FILE))

    def checkpoint_path(self, episode: int) -> Path:
        """Where the checkpoint taken after ``episode`` episodes goes."""
        if episode < 0:
            raise ValueError(f"episode must be >= 0, got {episode}")
        return self.checkpoints / f"episode_{episode:08d}.pt"

    def latest_checkpoint(self) -> tuple[int, Path] | None:
        """The (episode, path) of the newest checkpoint, or None when there is none."""
        found = []
        for file in self.checkpoints.iterdir():
            match = _CHECKPOINT_NAME.match(file.name)
            if match and file.is_file():
                found.append((int(match.group(1)), file))
        return max(found) if found else None
