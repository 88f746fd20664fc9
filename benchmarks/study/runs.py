"""A sweep's runs, for both of its backends: each run as a ``Job``, its state on disk (new,
finished, unfinished, or committed: finished in the results folder), what is left to run and how,
the check that a run reached its end, and a run's line in the final table (``RunReport``).

``benchmarks.study.sweep`` (the driver, local backend) and ``benchmarks.study.ray_backend``
both import these from here, and the Ray backend never imports the driver: the driver imports
the backend (lazily, so the core install runs without Ray), the backend imports this module.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from amtc.runs.config import config_to_dict, load_config, read_config
from amtc.runs.run_dir import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    LOCK_FILE,
    METRICS_FILE,
    RunLock,
    RunLockedError,
    checkpoint_files,
    prune_checkpoint_folder,
)
from amtc.runs.sections import Config
from benchmarks.study.stats import read_metrics
from benchmarks.study.sweep_errors import SweepError

COMMITTED = "committed"
"""The state of a run whose committed copy (``Job.results``) is finished: nothing to run."""

REPO = Path(__file__).resolve().parents[2]
"""The repository's root: the working folder of the trainers the sweep starts."""


@dataclass(frozen=True)
class Job:
    """One run of the sweep: ``condition`` names it (its folder ``OUT/CONDITION/seedK``), ``preset``
    is the preset its config starts from, ``overrides`` the condition's, the sweep's common ones and
    the sweep's own. ``env_steps`` is the budget, None for the config's episodes. ``results`` is
    the folder its small files are committed to, None when the sweep commits nothing."""

    preset: str
    seed: int
    path: Path
    overrides: tuple[str, ...]
    env_steps: int | None
    condition: str = ""
    results: Path | None = None

    @property
    def name(self) -> str:
        return f"{self.condition or self.preset} seed {self.seed}"

    @property
    def log(self) -> Path:
        return self.path.parent / f"{self.path.name}.log"

    def config(self) -> Config:
        return load_config(self.preset, self.overrides)

    def command(self, resume: bool = False) -> list[str]:
        if resume:
            return [sys.executable, "-m", "amtc.train", "--resume", str(self.path)]
        return [sys.executable, "-m", "amtc.train", "--config", self.preset, "--out", str(self.path),
                *self.overrides]


def run_state(job: Job) -> str:
    """``new`` (no run yet), ``finished`` (its metrics reach the budget and its newest
    checkpoint) or ``unfinished``.

    Raises ``SweepError`` when the folder holds something else than this job's run, or a
    ``metrics.csv`` that cannot be read."""
    path = job.path
    if not path.exists() or (path.is_dir() and all(p.name == LOCK_FILE for p in path.iterdir())):
        return "new"
    if not (path / CONFIG_FILE).is_file():
        raise SweepError(f"{path} is not empty and holds no {CONFIG_FILE}: not a run of this "
                         f"sweep; move it away")
    expected = check_config(job, path)
    last = last_row(job.path)
    if last is not None and reached_end(expected, last) and last[0] >= newest_checkpoint(job):
        return "finished"
    return "unfinished"


def check_config(job: Job, folder: Path) -> Config:
    """The job's config, after checking that ``folder``'s saved one is the same (``SweepError``
    otherwise: the folder holds another run, which is never overwritten)."""
    expected = job.config()
    if config_to_dict(read_config(folder / CONFIG_FILE)) != config_to_dict(expected):
        raise SweepError(f"{folder} holds a run with another config than this sweep's (other "
                         f"overrides or budget?); use another --out or --results, or move it away")
    return expected


def reached_end(config: Config, last: tuple[float, float]) -> bool:
    """Whether a run whose last metrics row is (episode, env steps) ran as far as ``config`` asks:
    its episodes, or its env-step budget when it has one."""
    episode, steps = last
    return episode >= config.episodes or (config.env_steps is not None and steps >= config.env_steps)


def last_row(folder: Path) -> tuple[float, float] | None:
    """The episode and env steps of the last row of a run folder's ``metrics.csv``, None when it
    has none; a file that cannot be read is a ``SweepError`` naming it."""
    metrics = folder / METRICS_FILE
    if not metrics.is_file():
        return None
    try:
        columns = read_metrics(metrics)
    except ValueError as error:
        raise SweepError(f"{error}; move it away (a resumed run writes back the rows its "
                         f"checkpoint holds)") from None
    steps, episodes = columns.get("env_steps"), columns.get("episode")
    if steps is None or episodes is None or steps.size == 0:
        return None
    return float(episodes[-1]), float(steps[-1])


def newest_checkpoint(job: Job) -> int:
    """The episode of the run's newest checkpoint (by its file name), 0 when it has none."""
    found = checkpoint_files(job.path / CHECKPOINT_DIR)
    return found[-1][0] if found else 0


def drop_older_checkpoints(job: Job) -> list[Path]:
    """Delete a finished run's checkpoints but its newest, each with its checksum file; returns
    the files deleted. The trainer keeps two (a torn newest leaves one to resume from); once the
    run is finished and committed the older one serves nothing, and in the random layout a
    checkpoint holds the replay buffers (1.9-3.6 GB). The newest stays, for ``amtc.evaluate``
    and ``--resume DIR episodes=N``."""
    return prune_checkpoint_folder(job.path / CHECKPOINT_DIR, kept=1)


def short_of_budget(job: Job) -> str:
    """Why a run whose trainer exited 0 is not finished, or "" when it is: a run below its
    budget is never done."""
    try:
        if run_state(job) == "finished":
            return ""
        last = last_row(job.path)
    except SweepError as error:
        return f"exit 0, but {error}"
    where = "no rows" if last is None else f"ends at episode {last[0]:.0f}, {last[1]:,.0f} env steps"
    budget = f"{job.env_steps:,} env steps" if job.env_steps is not None else f"{job.config().episodes:,} episodes"
    return (f"exit 0 short of the budget: {METRICS_FILE} {where} (budget {budget}, "
            f"newest checkpoint after episode {newest_checkpoint(job)})")


def can_resume(job: Job, resume_supported: bool) -> bool:
    return resume_supported and any((job.path / CHECKPOINT_DIR).glob("episode_*.pt"))


def remove_run(path: Path) -> None:
    """Delete an unfinished run's files to start it again, holding its ``run.lock`` throughout,
    so that a trainer still writing the folder never has it pulled from under it. The lock file
    stays: a trainer that waits for the lock waits on this file, not on a new one."""
    try:
        lock = RunLock(path)
    except RunLockedError as error:
        raise SweepError(f"{path} is in use by another training process (pid {error.pid}); it is "
                         f"not removed: wait for that process to end, or stop it") from None
    try:
        for child in path.iterdir():
            if child.name == LOCK_FILE:
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    finally:
        lock.release()


def job_state(job: Job) -> str:
    """``committed`` when the job's committed copy is finished (its run folder is then not looked
    at: on a fresh machine it is gone), else its run folder's ``run_state``."""
    if job.results is not None and committed_finished(job):
        return COMMITTED
    return run_state(job)


def committed_finished(job: Job) -> bool:
    """Whether the job's results folder holds a finished run of its config. A folder with
    another config is a ``SweepError``: committed results are never overwritten by another run."""
    folder = job.results
    if folder is None or not (folder / CONFIG_FILE).is_file():
        return False
    expected = check_config(job, folder)
    last = last_row(folder)
    return last is not None and reached_end(expected, last)


def pending_runs(jobs: Sequence[Job], resume_supported: bool) -> tuple[list[Job], list[tuple[Job, list[str], str]]]:
    """The finished (or committed) jobs, and every other one with the command that runs it and
    how (``new``, ``resume``, or ``unfinished``: a run without a checkpoint, deleted here to start
    over)."""
    states = {job: job_state(job) for job in jobs}
    todo = []
    for job in jobs:
        if states[job] in ("finished", COMMITTED):
            continue
        resume = states[job] == "unfinished" and can_resume(job, resume_supported)
        if states[job] == "unfinished" and not resume:
            remove_run(job.path)
        todo.append((job, job.command(resume), "resume" if resume else states[job]))
    return [job for job in jobs if states[job] in ("finished", COMMITTED)], todo


@dataclass(frozen=True)
class RunReport:
    """One run's line in the sweep's final table."""

    job: Job
    outcome: str
    attempts: int
    seconds: float | None
    where: str
    error: str
