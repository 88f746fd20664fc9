"""Learners as processes, a few at a time, each on a wall-time budget: what the learning-speed
comparison and the peer tuning share.

Each learner is one process with one torch thread (``OMP_NUM_THREADS=1``), so ``parallel`` of them
share that many cores. A learner either stops itself when its time is up (an SB3 peer) or is sent
SIGINT, a clean stop, ``budget_s`` after its clock file appears (an amtc run: its ``config.yaml``, written
when its setup is done). One that fails, or runs too far past its budget, stops every other and
raises :class:`LearnerFailed` with its log's tail; the ones that finished before have had their
``finished`` callback, so their results are kept.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

STOP_GRACE_S = 300.0
"""How long a stopped learner may take to save and exit."""
STARTUP_LIMIT_S = 600.0
"""How long a learner may take to set up before it is given up."""
POLL_S = 0.2


class LearnerFailed(Exception):
    """A learner exited with an error or ran too long: the message names it and ends with its log."""


@dataclass(frozen=True)
class Learner:
    """One learner's process. ``clock_file`` is None for a learner that stops itself."""

    name: str
    command: tuple[str, ...]
    log: Path
    budget_s: float
    clock_file: Path | None = None


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def interrupt_on_sigterm() -> None:
    """Make SIGTERM stop a command as Ctrl-C does: its learners stopped, what they finished kept."""
    signal.signal(signal.SIGTERM, _interrupt)


def log_tail(path: Path, lines: int = 20) -> str:
    text = path.read_text(errors="replace").splitlines() if path.exists() else []
    return "\n".join(text[-lines:])


def _kill(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.kill()
        process.wait()


class _Running:
    def __init__(self, learner: Learner, handle) -> None:
        self.learner = learner
        self.process = subprocess.Popen(learner.command, stdout=handle, stderr=subprocess.STDOUT,
                                        env={**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
        self.launched = time.monotonic()
        self.clock_started: float | None = None
        self.stop_sent: float | None = None

    def check(self, now: float) -> int | None:
        """The exit code once it has ended well; None while it runs; raises if it failed."""
        learner, process = self.learner, self.process
        if learner.clock_file is not None and self.clock_started is None and learner.clock_file.exists():
            self.clock_started = now
        code = process.poll()
        if code is None:
            due = self.clock_started is not None and now >= self.clock_started + learner.budget_s
            if due and self.stop_sent is None:
                process.send_signal(signal.SIGINT)
                self.stop_sent = now
            if self.stop_sent is not None and now > self.stop_sent + STOP_GRACE_S:
                _kill(process)
            elif now > self.launched + learner.budget_s + STARTUP_LIMIT_S + STOP_GRACE_S:
                raise LearnerFailed(f"{learner.name} ran {STARTUP_LIMIT_S + STOP_GRACE_S:.0f} s past its budget:\n"
                                    f"{log_tail(learner.log)}")
            return None
        stopped = self.stop_sent is not None and code in (130, -signal.SIGINT)
        if code != 0 and not stopped:
            raise LearnerFailed(f"{learner.name} failed (exit {code}):\n{log_tail(learner.log)}")
        return code


def run_learners(learners: Sequence[Learner], parallel: int, finished: Callable[[Learner], None]) -> None:
    """Run ``learners`` in order, at most ``parallel`` at once; call ``finished`` as each ends well."""
    if parallel < 1:
        raise ValueError(f"parallel must be at least 1, got {parallel}")
    waiting = list(learners)
    running: list[_Running] = []
    with contextlib.ExitStack() as files:
        try:
            while waiting or running:
                while waiting and len(running) < parallel:
                    learner = waiting.pop(0)
                    learner.log.parent.mkdir(parents=True, exist_ok=True)
                    running.append(_Running(learner, files.enter_context(open(learner.log, "w"))))
                now = time.monotonic()
                for item in list(running):
                    if item.check(now) is not None:
                        running.remove(item)
                        finished(item.learner)
                time.sleep(POLL_S)
        finally:
            for item in running:
                _kill(item.process)
