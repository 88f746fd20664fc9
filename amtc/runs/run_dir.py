"""The run directory: the saved config, checkpoints, TensorBoard logs and the metrics table.

Layout of a run folder::

    config.yaml      the resolved config (written atomically at creation; on resume only the
                     ``episodes`` extension may change it)
    metrics.csv      one row per evaluated episode, fixed columns (see ``metric_columns``)
    trials.csv       one row per trial of every finished episode (see ``TRIAL_COLUMNS``)
    checkpoints/     episode_00000010.pt, ... each with its SHA-256 in episode_00000010.pt.sha256
    tensorboard/     event files
    run.lock         locked (``flock``) by the one process writing the run; holds its pid

A folder with a checkpoint is a run and is never overwritten: resume it (``RunDir.open``) or
pick another folder. A folder whose run ended before its first checkpoint can be started again.
Every write that a crash could tear is atomic (a temp file in the same folder, fsync,
``os.replace``) or an fsync'd append of one whole row; the temp files a kill leaves are deleted
when the run is next opened for writing. ``docs/run-folder.md`` lists the guarantees.
"""

from __future__ import annotations

import csv
import io
import logging
import os
import re
import weakref
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from amtc.runs.config import read_config, save_config
from amtc.runs.files import CHECKSUM_SUFFIX, UserError, atomic_write_bytes, checksum_path, write_error
from amtc.runs.sections import Config, ConfigError

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.yaml"
METRICS_FILE = "metrics.csv"
TRIALS_FILE = "trials.csv"
FINAL_ATTEMPTS_FILE = "final_attempts.csv"
CHECKPOINT_DIR = "checkpoints"
TENSORBOARD_DIR = "tensorboard"
LOCK_FILE = "run.lock"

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
    "test_success_rate",
    "test_racetrack_success_rate",
    "test_final_distance",
    "test_racetrack_final_distance",
    "hard_success_rate",
    "hard_final_distance",
    "student_reward_last100",
    "teacher_reward_last100",
    "goal_distance",
    "loss_student_actor",
    "loss_student_critic",
    "loss_bc",
    "loss_teacher_actor",
    "loss_teacher_critic",
    "collect_time",
    "store_time",
    "update_time",
    "eval_time",
    "checkpoint_time",
)
"""Columns of every run's metrics table; ``metric_columns`` adds one per teacher.
``teacher_reward_last100`` is the mean over teachers; ``goal_distance`` the mean distance of the
goals from the start. ``test_*`` are the test sets (``eval.test_goals``), which nothing is chosen
by. ``hard_*`` are the harder set (``eval.hard_goals``), filled in the row of the episode the run
ended at and empty in the others. ``collect_time``, ``store_time``, ``update_time``, ``eval_time``
and ``checkpoint_time`` are the run's seconds so far in each part of the loop
(:data:`amtc.experiment.train_state.PHASES`); ``wall_time`` is their sum and the rest (storing
trials, logging)."""

TIME_COLUMNS = ("wall_time", "collect_time", "store_time", "update_time", "eval_time", "checkpoint_time")
"""The columns that measure time: the only ones two runs of one seed may differ in."""

TEST_COLUMNS = ("test_success_rate", "test_racetrack_success_rate", "test_final_distance",
                "test_racetrack_final_distance")
"""The test sets' columns."""

HARD_COLUMNS = ("hard_success_rate", "hard_final_distance")
"""The harder set's columns."""

LATER_COLUMNS = (*TIME_COLUMNS[1:], *TEST_COLUMNS, *HARD_COLUMNS)
"""Columns added after the first runs: a metrics table without some of them (a run started by an
older amtc) is widened, its rows getting empty cells there, so the run can be resumed."""

TRIAL_COLUMNS: tuple[str, ...] = (
    "episode",
    "env_steps",
    "teacher",
    "trial",
    "goal_x",
    "goal_y",
    "goal_distance",
    "success",
    "final_distance",
    "student_steps",
    "student_reward",
    "teacher_reward",
    "goal_blocked",
)
"""Columns of ``trials.csv``, one row per trial (:mod:`amtc.runs.trial_log` says what each holds)."""

LATER_TRIAL_COLUMNS = ("goal_blocked",)
"""Trial columns added after the first runs: an older ``trials.csv`` is widened, as the metrics are."""

_CHECKPOINT_NAME = re.compile(r"^episode_(\d+)\.pt$")
_CHECKPOINT_FILE = re.compile(r"^episode_\d+\.pt(\.sha256)?$")
_TEMP_FILE = re.compile(r"^\.(.+)\.[A-Za-z0-9_]+\.tmp$")
"""A temp file of an atomic write of ``group(1)`` (``files.temp_name``; older ones from tempfile)."""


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


def _widened(header: Sequence[str], lines: list[list[str]], columns: Sequence[str],
             later: Sequence[str]) -> list[list[str]] | None:
    """``lines`` (of ``header``) with empty cells in ``columns`` they lack, when all they lack is
    in ``later`` and the rest is in order; None when they are a table of other columns."""
    if list(header) != [c for c in columns if c in header] or not set(columns) - set(header) <= set(later):
        return None
    return [[dict(zip(header, line)).get(c, "") for c in columns] for line in lines]


class MetricsError(UserError, ValueError):
    """A run's table (``metrics.csv``, ``trials.csv``) is not one this run wrote (not text, torn
    cells, other columns)."""


class EpisodeTable:
    """A CSV table with a fixed column list, its rows in episode order (an ``episode`` column).

    The header is written once, when the file is new; reopening checks it (a table lacking only
    ``later`` columns is widened). Rows are appended whole, flushed and fsync'd, so a crash loses
    at most the rows being written (a torn last line is ignored on reading and dropped by
    ``truncate_after``, which a resumed run calls with its checkpoint's episode).
    """

    MOVE_AWAY = "move it away"
    """What a damaged file's error tells the user to do."""

    def __init__(self, path: str | Path, columns: Sequence[str], later: Sequence[str] = ()):
        self.path = Path(path)
        self.columns = list(columns)
        self.later = tuple(later)
        if len(set(self.columns)) != len(self.columns) or "episode" not in self.columns:
            raise ValueError(f"table columns must be unique and include 'episode', got {self.columns}")
        self._at = self.columns.index("episode")
        self._rows: list[list[str]] = []
        if self.path.is_file() and self.path.stat().st_size > 0:
            header, *self._rows = self._read_lines()
            widened = None if header == self.columns else _widened(header, self._rows, self.columns, self.later)
            if widened is not None:
                self._write(widened)
                header = self.columns
            if header != self.columns:
                missing = [c for c in self.columns if c not in header]
                extra = [c for c in header if c not in self.columns]
                raise MetricsError(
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
        """Header and complete rows as strings; a torn (unterminated) last line is skipped.
        A file that is not such a table raises :class:`MetricsError` naming it."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except UnicodeDecodeError as error:
            raise MetricsError(f"{self.path} is not a text (UTF-8) table ({error}); {self.MOVE_AWAY}") from None
        if text and not text.endswith("\n"):
            logger.warning("%s: ignoring a torn last line %r", self.path, text[text.rfind("\n") + 1 :])
            text = text[: text.rfind("\n") + 1]
        lines = list(csv.reader(io.StringIO(text)))
        if not lines:
            raise MetricsError(f"{self.path} has no header line; {self.MOVE_AWAY}")
        header = lines[0]
        at = header.index("episode") if "episode" in header else None
        for number, line in enumerate(lines[1:], start=2):
            if len(line) != len(header):
                raise MetricsError(f"{self.path}, line {number}: {len(line)} cells, expected "
                                   f"{len(header)}; {self.MOVE_AWAY}")
            try:
                cells = [_parse(cell) for cell in line]
            except ValueError:
                raise MetricsError(f"{self.path}, line {number}: a cell is not a number; {self.MOVE_AWAY}") from None
            if at is not None and not isinstance(cells[at], int):
                raise MetricsError(f"{self.path}, line {number}: the episode is not an integer; {self.MOVE_AWAY}")
        return lines

    def _episode(self, cells: Sequence[str]) -> int:
        return int(cells[self._at])

    def _cells(self, row: Mapping[str, Any]) -> list[str]:
        """A row's cells: exactly the columns as keys; a None value leaves the cell empty."""
        unknown = [k for k in row if k not in self.columns]
        missing = [c for c in self.columns if c not in row]
        if unknown or missing:
            raise ValueError(f"row for {self.path}: unknown keys {unknown}, missing keys {missing}")
        if isinstance(row["episode"], bool) or not isinstance(row["episode"], int):
            raise ValueError(f"row for {self.path}: episode must be an integer, got {row['episode']!r}")
        return [_cell(c, row[c]) for c in self.columns]

    def _write(self, rows: list[list[str]]) -> None:
        """Replace the file by the header and ``rows``, atomically."""
        atomic_write_bytes(self.path, self._format([self.columns, *rows]))
        self._rows = rows

    def _append(self, rows: list[list[str]]) -> None:
        """Add whole rows at the end of the file, in one fsync'd write."""
        with open(self.path, "ab") as f:
            f.write(self._format(rows))
            f.flush()
            os.fsync(f.fileno())
        self._rows.extend(rows)

    def rows(self) -> list[dict[str, int | float | None]]:
        """The rows written so far, cells parsed as int, float or None (empty)."""
        header, *lines = self._read_lines()
        return [{k: _parse(v) for k, v in zip(header, line)} for line in lines]

    def truncate_after(self, episode: int) -> None:
        """Drop the rows with ``episode`` greater than the given one (rows written after the
        checkpoint a run resumes from), atomically."""
        _, *lines = self._read_lines()
        self._write([line for line in lines if self._episode(line) <= episode])

    def last_episode(self) -> int | None:
        """Episode of the last row, or None when there is none."""
        rows = self.rows()
        return None if not rows else rows[-1]["episode"]


class MetricsWriter(EpisodeTable):
    """``metrics.csv``: one evaluation row per episode.

    A row for the episode of the last row replaces it (atomically): a run that reaches its
    env-step budget in a batch that ended no episode evaluates again, at the same episode.

    The writer keeps a copy of the rows it has written, for the checkpoints (``saved``): rows
    the file later loses (a copy cut short, an edit) are written back on resume (``restore``).
    """

    MOVE_AWAY = "move it away: a resumed run writes back the rows its checkpoint holds"

    def __init__(self, path: str | Path, columns: Sequence[str]):
        super().__init__(path, columns, later=LATER_COLUMNS)

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row (:meth:`EpisodeTable._cells`); a row for the episode of the last row
        replaces that row."""
        cells = self._cells(row)
        if self._rows and self._episode(self._rows[-1]) == row["episode"]:
            self._write([*self._rows[:-1], cells])
            return
        self._append([cells])

    def clear(self, columns: Sequence[str]) -> None:
        """Empty ``columns`` in every row, atomically (a resumed run's harder set, which belongs
        to the row its run ends at)."""
        indices = [self.columns.index(column) for column in columns if column in self.columns]
        if any(row[index] for row in self._rows for index in indices):
            self._write([[("" if k in indices else cell) for k, cell in enumerate(row)] for row in self._rows])

    def saved(self) -> dict[str, list]:
        """The columns and the rows written so far, as strings: what a checkpoint keeps."""
        return {"columns": list(self.columns), "rows": [list(cells) for cells in self._rows]}

    def restore(self, saved: Mapping[str, list]) -> list[int]:
        """Write back the rows of ``saved`` (a checkpoint's copy) whose episodes the file lacks,
        in episode order, atomically; returns their episodes. The file's own rows are kept. A
        copy from before some of the ``later`` columns is widened as the file was."""
        rows = [list(cells) for cells in saved["rows"]]
        if list(saved["columns"]) != self.columns:
            rows = _widened(saved["columns"], rows, self.columns, self.later)
        if rows is None:
            logger.warning("%s: the checkpoint's copy of the rows has other columns; not compared", self.path)
            return []
        present = {self._episode(cells) for cells in self._rows}
        lost = [cells for cells in rows if self._episode(cells) not in present]
        if lost:
            self._write(sorted([*self._rows, *lost], key=self._episode))
        return [self._episode(cells) for cells in lost]


class TrialsWriter(EpisodeTable):
    """``trials.csv``: one row per trial, written episode by episode (:mod:`amtc.runs.trial_log`)."""

    MOVE_AWAY = "move it away: a resumed run starts a new one"

    def __init__(self, path: str | Path):
        super().__init__(path, TRIAL_COLUMNS, later=LATER_TRIAL_COLUMNS)

    def append(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write whole rows (each exactly the columns as keys), in one fsync'd append."""
        if rows:
            self._append([self._cells(row) for row in rows])


class RunNotFoundError(UserError, FileNotFoundError):
    """The folder is not there, or holds no run."""


class RunExistsError(UserError, FileExistsError):
    """The folder of a new run already holds one (or files a new run must not mix with)."""


class RunLockedError(UserError):
    """Another process is writing the run folder (``pid``: the holder's, as its lock file says)."""

    def __init__(self, message: str, pid: str):
        super().__init__(message)
        self.pid = pid


class RunLock:
    """An exclusive ``flock`` on ``run.lock`` in a run folder, held while a process writes it.

    The OS drops the lock when its process ends, however it ends, so a killed run never leaves a
    stale lock. The file keeps the holder's pid, for the message another process gets. The
    file descriptor is close-on-exec, so game worker processes do not inherit the lock.
    ``name`` locks another file of the folder the same way (the sweep driver's ``sweep.lock``).
    """

    def __init__(self, folder: Path, name: str = LOCK_FILE):
        try:
            import fcntl
        except ImportError:
            raise UserError("training needs a POSIX system (Linux, macOS) to lock its run folder") from None
        path = folder / name
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as error:
            raise write_error(path, error) from error
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise RunLockedError(
                f"{folder} is in use by another training process (pid {holder}); "
                f"wait for it to end, or stop it, before starting or resuming this run", holder
            ) from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        except OSError as error:
            os.close(fd)
            raise write_error(path, error) from error
        self._finalizer = weakref.finalize(self, os.close, fd)

    def release(self) -> None:
        """Unlock (closing the file is what unlocks); safe to call more than once."""
        self._finalizer()


def _is_run_file(name: str) -> bool:
    return name in (CONFIG_FILE, METRICS_FILE, TRIALS_FILE, FINAL_ATTEMPTS_FILE) or bool(_CHECKPOINT_FILE.match(name))


class RunDir:
    """One run's folder. Build it with ``create`` (a new run) or ``open`` (resume, evaluate).

    A run that writes the folder (``create``, ``open`` not ``read_only``) holds its lock
    (:class:`RunLock`) until ``close``. A folder opened ``read_only`` (for evaluation) is only
    read: nothing is created, locked or written in it, so a read-only copy of a run works, and
    ``metrics`` and ``trials`` are None.
    """

    def __init__(self, path: Path, config: Config, read_only: bool = False, lock: RunLock | None = None):
        self.path = path
        self.config = config
        self.read_only = read_only
        self.metrics: MetricsWriter | None = None
        self.trials: TrialsWriter | None = None
        self._lock = lock
        if read_only:
            return
        self.checkpoints.mkdir(exist_ok=True)
        self.tensorboard.mkdir(exist_ok=True)
        self.metrics = MetricsWriter(self.metrics_path, metric_columns(config.game.n_teachers))
        self.trials = TrialsWriter(self.trials_path)

    @property
    def config_path(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def metrics_path(self) -> Path:
        return self.path / METRICS_FILE

    @property
    def trials_path(self) -> Path:
        return self.path / TRIALS_FILE

    @property
    def final_attempts_path(self) -> Path:
        return self.path / FINAL_ATTEMPTS_FILE

    @property
    def checkpoints(self) -> Path:
        return self.path / CHECKPOINT_DIR

    @property
    def tensorboard(self) -> Path:
        return self.path / TENSORBOARD_DIR

    @staticmethod
    def check_new(path: str | Path) -> bool:
        """Raise :class:`RunExistsError` unless a new run may start in ``path``; writes nothing.

        Returns True when the folder holds an earlier attempt that ended before its first
        checkpoint (a ``config.yaml`` that reads as a run config, no checkpoint): such a folder
        cannot be resumed, so a new run starts again in it (``create`` clears the attempt).
        A folder with checkpoints is a run; checkpoints without a ``config.yaml`` belong to a run
        whose config is gone, and are never mixed with a new run's.
        """
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise RunExistsError(f"{path} exists and is not a folder; pick another --out")
        if not path.is_dir():
            return False
        checkpoints = checkpoint_files(path / CHECKPOINT_DIR)
        has_config = (path / CONFIG_FILE).is_file()
        if checkpoints and has_config:
            raise RunExistsError(
                f"{path} already holds a run (checkpoint after episode {checkpoints[-1][0]}); "
                f"use --resume to continue it or another --out for a new run"
            )
        if checkpoints:
            raise RunExistsError(
                f"{path / CHECKPOINT_DIR} holds checkpoints of an earlier run, but {path} has no "
                f"{CONFIG_FILE}: move them away or pick another --out"
            )
        if not has_config:
            if (path / METRICS_FILE).exists():
                raise RunExistsError(
                    f"{path} already holds a run ({METRICS_FILE} without {CONFIG_FILE}); "
                    f"pick another --out for a new run"
                )
            return False
        try:
            _read_run_config(path)
        except (UserError, ConfigError) as error:
            raise RunExistsError(
                f"{path} holds a {CONFIG_FILE} that is not a readable run config ({error}); "
                f"pick another --out"
            ) from error
        return True

    @classmethod
    def create(cls, path: str | Path, config: Config) -> RunDir:
        """Make a new run folder, lock it and save ``config`` in it; refuse a folder that holds a run.

        The check is made again under the lock, so two runs started at once on one folder cannot
        both create it: the second gets :class:`RunLockedError` or :class:`RunExistsError`.
        """
        path = Path(path)
        cls.check_new(path)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise write_error(path, error) from error
        lock = RunLock(path)
        try:
            if cls.check_new(path):
                logger.warning("%s holds an attempt that ended before its first checkpoint: "
                               "starting the run again in it", path)
                _clear_attempt(path)
            _remove_stale_files(path)
            save_config(config, path / CONFIG_FILE)
            return cls(path, config, lock=lock)
        except BaseException:
            lock.release()
            raise

    @classmethod
    def open(cls, path: str | Path, read_only: bool = False) -> RunDir:
        """Open an existing run folder with the config saved in it (``read_only``: see the class).

        Opened for writing, the folder is locked and the temp files of writes a crash cut short
        are deleted.
        """
        path = Path(path)
        if not path.is_dir():
            raise RunNotFoundError(f"run folder not found: {path}")
        if not (path / CONFIG_FILE).is_file():
            raise RunNotFoundError(f"{path} is not a run folder: {CONFIG_FILE} is missing")
        if read_only:
            return cls(path, _read_run_config(path), read_only=True)
        lock = RunLock(path)
        try:
            config = _read_run_config(path)
            _remove_stale_files(path)
            return cls(path, config, lock=lock)
        except BaseException:
            lock.release()
            raise

    def close(self) -> None:
        """Release the folder's lock (a run holds it from ``create`` / ``open`` until here)."""
        if self._lock is not None:
            self._lock.release()

    def __enter__(self) -> RunDir:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def checkpoint_path(self, episode: int) -> Path:
        """Where the checkpoint taken after ``episode`` episodes goes."""
        if episode < 0:
            raise ValueError(f"episode must be >= 0, got {episode}")
        return self.checkpoints / f"episode_{episode:08d}.pt"

    def checkpoint_files(self) -> list[tuple[int, Path]]:
        """(episode, path) of every checkpoint, oldest first (by episode, not by name)."""
        return checkpoint_files(self.checkpoints)

    def latest_checkpoint(self) -> tuple[int, Path] | None:
        """The (episode, path) of the newest checkpoint, or None when there is none."""
        found = self.checkpoint_files()
        return found[-1] if found else None


def checkpoint_files(folder: Path) -> list[tuple[int, Path]]:
    """(episode, path) of every checkpoint in a run's ``checkpoints/`` folder, oldest first (by
    episode, not by name); public so that tools outside the trainer (the study's sweep) read a
    run's checkpoints without opening the run."""
    if not folder.is_dir():
        return []
    found = []
    for file in folder.iterdir():
        match = _CHECKPOINT_NAME.match(file.name)
        if match and file.is_file():
            found.append((int(match.group(1)), file))
    return sorted(found)


def prune_checkpoint_folder(folder: Path, kept: int) -> list[Path]:
    """Delete all but the ``kept`` newest checkpoints in ``folder``, each with its checksum file;
    returns the files deleted. A folder, not a :class:`RunDir`, so that a finished run can be
    pruned without opening (and locking) it, as the study's sweep does once it is committed."""
    if kept < 1:
        raise ValueError(f"kept must be >= 1 (a run keeps its newest checkpoint), got {kept}")
    deleted = []
    for _, old in checkpoint_files(folder)[:-kept]:
        for file in (old, checksum_path(old)):
            if file.exists():
                file.unlink()
                deleted.append(file)
    return deleted


def _read_run_config(path: Path) -> Config:
    file = path / CONFIG_FILE
    try:
        return read_config(file)
    except UnicodeDecodeError as error:
        raise RunNotFoundError(f"{file} is not a text (UTF-8) config file: {error}") from error


def _clear_attempt(path: Path) -> None:
    """Remove what an attempt without a checkpoint left: its metrics and trials rows and
    TensorBoard events."""
    (path / METRICS_FILE).unlink(missing_ok=True)
    (path / TRIALS_FILE).unlink(missing_ok=True)
    (path / FINAL_ATTEMPTS_FILE).unlink(missing_ok=True)
    tensorboard = path / TENSORBOARD_DIR
    if tensorboard.is_dir():
        for events in tensorboard.rglob("events.out.tfevents.*"):
            events.unlink()


def _remove_stale_files(path: Path) -> None:
    """Delete the temp files of writes a crash cut short, and checksums whose checkpoint is gone.

    Only called under the folder's lock: no other process is writing, so every such file is stale.
    """
    removed = 0
    freed = 0
    for folder in (path, path / CHECKPOINT_DIR):
        if not folder.is_dir():
            continue
        for file in folder.iterdir():
            temp = _TEMP_FILE.match(file.name)
            stale = temp is not None and _is_run_file(temp.group(1))
            if not stale and file.name.endswith(CHECKSUM_SUFFIX):
                stale = bool(_CHECKPOINT_FILE.match(file.name)) and not file.with_suffix("").exists()
            if stale and file.is_file():
                freed += file.stat().st_size
                file.unlink()
                removed += 1
    if removed:
        logger.info("%s: removed %d temp file(s) left by an interrupted write (%.1f MB)",
                    path, removed, freed / 1e6)
