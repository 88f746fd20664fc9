"""A study's committed results: each finished run's small files, copied where git keeps them.

Why: a study's runs take hours and its machine may not last; the run folders (checkpoints,
buffers) stay out of git, but each finished run's ``metrics.csv``, ``config.yaml``, ``trials.csv`` and
``final_attempts.csv`` are copied to ``RESULTS/CONDITION/seedK/`` as it finishes, with a ``command.txt``
that names the commit and the command that reproduces the run from scratch. The sweep treats a
run whose committed copy is finished as done (``runs.job_state``), so on a fresh machine it runs
only what is missing, and the summary reads nothing else.

Which commit: the code a run depends on is the trainer's (``TRAINER_PATHS``); commits that differ
elsewhere (the results committed as they come, docs, the benchmarks) ran the same code. A tree is
dirty when those paths have uncommitted changes. ``command.txt`` also keeps the trainer code's
fingerprint (``trainer_fingerprint``), so runs stay comparable after the commit they name is gone
(a study's worktree branch that was not kept).
"""

from __future__ import annotations

import hashlib
import re
import shlex
import subprocess
from dataclasses import dataclass
from pathlib import Path

from amtc.runs.files import atomic_write_bytes, write_error
from amtc.runs.run_dir import CONFIG_FILE, FINAL_ATTEMPTS_FILE, METRICS_FILE, TRIALS_FILE
from benchmarks.study.runs import REPO, Job

COMMAND_FILE = "command.txt"
TRAINER_PATHS = ("amtc", "configs", "pyproject.toml")
"""The files a run's results depend on: the trainer, its presets, its pinned dependencies."""

_COMMIT_LINE = re.compile(r"^# commit (\S+) \((clean|dirty|unknown)\)$")
_TRAINER_LINE = re.compile(r"^# trainer code ([0-9a-f]{40})\b")


@dataclass(frozen=True)
class Source:
    """The code a run ran: its commit (None: not a git checkout), whether ``TRAINER_PATHS``
    had uncommitted changes (None: unknown) and the commit's trainer fingerprint (None: unknown)."""

    commit: str | None
    dirty: bool | None
    trainer: str | None = None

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
    """The checkout's HEAD, whether the trainer's files differ from it, and its fingerprint."""
    head = _git("rev-parse", "HEAD")
    if head is None or head.returncode != 0:
        return Source(None, None)
    status = _git("status", "--porcelain", "--", *TRAINER_PATHS)
    dirty = None if status is None or status.returncode != 0 else bool(status.stdout.strip())
    commit = head.stdout.strip()
    return Source(commit, dirty, trainer_fingerprint(commit))


def trainer_fingerprint(commit: str) -> str | None:
    """The SHA-1 of the git object ids of ``TRAINER_PATHS`` at ``commit`` (``git rev-parse
    COMMIT:amtc COMMIT:configs COMMIT:pyproject.toml``, one a line): equal exactly when the two
    commits hold the same trainer code. None when this repository does not have the commit."""
    if not re.fullmatch(r"[0-9a-f]{4,40}", commit):
        return None
    result = _git("rev-parse", *(f"{commit}:{path}" for path in TRAINER_PATHS))
    if result is None or result.returncode != 0:
        return None
    return hashlib.sha1(result.stdout.encode("ascii")).hexdigest()


def reproduce_command(job: Job) -> str:
    """The trainer command that runs ``job`` from scratch, from the repository root."""
    try:
        out = job.path.resolve().relative_to(REPO)
    except ValueError:
        out = job.path
    return shlex.join(["python", "-m", "amtc.train", "--config", job.preset, "--out", str(out), *job.overrides])


def command_text(job: Job, source: Source) -> str:
    """``command.txt``: the commit line and the trainer's fingerprint (read back by
    ``read_source``), and the command."""
    trainer = "" if source.trainer is None else (
        f"# trainer code {source.trainer} (benchmarks.study.committed.trainer_fingerprint of that commit)\n")
    return (f"# commit {source.label}\n{trainer}"
            f"# {job.name}: from the repository root of a checkout of that commit, this command runs it "
            f"from scratch (any --out will do):\n"
            f"{reproduce_command(job)}\n")


def read_source(folder: str | Path) -> Source:
    """The source a committed run names in its ``command.txt``; unknown when it has none. An
    older file without the fingerprint line gives ``trainer`` None."""
    path = Path(folder) / COMMAND_FILE
    if not path.is_file():
        return Source(None, None)
    lines = path.read_text(encoding="utf-8").splitlines()
    match = _COMMIT_LINE.match(lines[0]) if lines else None
    if match is None:
        return Source(None, None)
    commit, state = match.groups()
    trainer = next((found.group(1) for line in lines[1:2] if (found := _TRAINER_LINE.match(line))), None)
    return Source(None if commit == "unknown" else commit, None if state == "unknown" else state == "dirty", trainer)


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
