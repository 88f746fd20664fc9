"""A study's committed results: each finished run's small files, copied where git keeps them.

Why: a study's runs take hours and its machine may not last; the run folders (checkpoints,
buffers) stay out of git, but each finished run's ``metrics.csv``, ``config.yaml``, ``trials.csv`` and
``final_attempts.csv`` are copied to ``RESULTS/CONDITION/seedK/`` as it finishes, with a ``command.txt``
that names the commit and the command that reproduces the run from scratch. The sweep treats a
run whose committed copy is finished as done (``runs.job_state``), so on a fresh machine it runs
only what is missing, and the summary reads nothing else.

Which commit: the code a run depends on is the trainer's (``TRAINER_PATHS``); commits that differ
elsewhere (the results committed as they come, docs, the benchmarks) ran the same code. A tree is
dirty when those paths have uncommitted changes.
"""

from __future__ import annotations

import re
import shlex
import subprocess
from dataclasses import dataclass
from pathlib import Path

from amtc.experiment.files import atomic_write_bytes, write_error
from amtc.experiment.run_dir import CONFIG_FILE, FINAL_ATTEMPTS_FILE, METRICS_FILE, TRIALS_FILE
from benchmarks.study.runs import REPO, Job

COMMAND_FILE = "command.txt"
TRAINER_PATHS = ("amtc", "configs", "pyproject.toml")
"""The files a run's results depend on: the trainer, its presets, its pinned dependencies."""

_COMMIT_LINE = re.compile(r"^# commit (\S+) \((clean|dirty|unknown)\)$")


@dataclass(frozen=True)
class Source:
    """The code a run ran: its commit (None: not a git checkout) and whether ``TRAINER_PATHS``
    had uncommitted changes (None: unknown)."""

    commit: str | None
    dirty: bool | None

    @property
    def label(self) -> str:
        """``SHA (clean)``, ``SHA (dirty)``, ``unknown (unknown)``: the form ``command.txt`` keeps."""
        state = "unknown" if self.dirty is None else "dirty" if self.dirty else "clean"
        return f"{self.commit or 'unknown'} ({state})"


def _git(*arguments: str) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", *arguments], cwd=REPO, capture_output=True, text=True, timeout=30)
    except OSError:
        return None


def git_source() -> Source:
    """The checkout's HEAD and whether the trainer's files differ from it."""
    head = _git("rev-parse", "HEAD")
    if head is None or head.returncode != 0:
        return Source(None, None)
    status = _git("status", "--porcelain", "--", *TRAINER_PATHS)
    dirty = None if status is None or status.returncode != 0 else bool(status.stdout.strip())
    return Source(head.stdout.strip(), dirty)


def same_trainer_code(first: str, second: str) -> bool:
    """Whether two commits hold the same ``TRAINER_PATHS`` (False when git cannot tell)."""
    if first == second:
        return True
    result = _git("diff", "--quiet", first, second, "--", *TRAINER_PATHS)
    return result is not None and result.returncode == 0


def reproduce_command(job: Job) -> str:
    """The trainer command that runs ``job`` from scratch, from the repository root."""
    try:
        out = job.path.resolve().relative_to(REPO)
    except ValueError:
        out = job.path
    return shlex.join(["python", "-m", "amtc.train", "--config", job.preset, "--out", str(out), *job.overrides])


def command_text(job: Job, source: Source) -> str:
    """``command.txt``: the commit line (read back by ``read_source``) and the command."""
    return (f"# commit {source.label}\n"
            f"# {job.name}: from the repository root of a checkout of that commit, this command runs it "
            f"from scratch (any --out will do):\n"
            f"{reproduce_command(job)}\n")


def read_source(folder: str | Path) -> Source:
    """The source a committed run names in its ``command.txt``; unknown when it has none."""
    path = Path(folder) / COMMAND_FILE
    if not path.is_file():
        return Source(None, None)
    match = _COMMIT_LINE.match(path.read_text(encoding="utf-8").partition("\n")[0])
    if match is None:
        return Source(None, None)
    commit, state = match.groups()
    return Source(None if commit == "unknown" else commit, None if state == "unknown" else state == "dirty")


def publish(job: Job, source: Source) -> list[Path]:
    """Copy a finished run's small files to ``job.results`` and write its ``command.txt``;
    returns the files written. ``metrics.csv`` goes last, so a copy cut short never looks
    finished; a ``trials.csv`` or ``final_attempts.csv`` left there by an earlier copy, when this run has
    none, is removed."""
    if job.results is None:
        return []
    try:
        job.results.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise write_error(job.results, error) from error
    written = []
    for name in (TRIALS_FILE, FINAL_ATTEMPTS_FILE):
        stale = job.results / name
        if not (job.path / name).is_file() and stale.is_file():
            stale.unlink()
    for name in (CONFIG_FILE, TRIALS_FILE, FINAL_ATTEMPTS_FILE):
        if (job.path / name).is_file():
            atomic_write_bytes(job.results / name, (job.path / name).read_bytes())
            written.append(job.results / name)
    atomic_write_bytes(job.results / COMMAND_FILE, command_text(job, source).encode("utf-8"))
    atomic_write_bytes(job.results / METRICS_FILE, (job.path / METRICS_FILE).read_bytes())
    return [*written, job.results / COMMAND_FILE, job.results / METRICS_FILE]
