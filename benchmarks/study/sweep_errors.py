"""What the sweep driver and its Ray backend share about failures: the one ``SweepError`` class,
the line that says why a trainer failed, the parent-death signal that keeps a trainer from
outliving the process that started it, and the warning a killed trainer should not print.

``benchmarks.study.sweep``, ``benchmarks.study.runs`` and ``benchmarks.study.ray_backend`` import
``SweepError`` from here, so the driver run as ``python -m benchmarks.study.sweep`` (its module is
then ``__main__``) catches the errors the Ray backend raises. The Ray backend ships this module to
its workers by value, so it imports nothing of this repository.
"""

from __future__ import annotations

import ctypes
import os
import re
import signal
import sys
from collections.abc import Callable
from pathlib import Path

_PR_SET_PDEATHSIG = 1

KILLED_TRAINER_WARNINGS = "ignore::UserWarning:multiprocessing.resource_tracker"
"""A ``PYTHONWARNINGS`` filter for the sweep's trainers. A trainer killed with SIGKILL leaves the
named semaphores of its (torchrl) replay buffers to multiprocessing's resource tracker, which
removes them and warns "There appear to be 16 leaked semaphore objects": nothing is left
behind, so the warning would only mislead whoever reads the run's log."""


class SweepError(RuntimeError):
    """The sweep cannot go on safely (a folder holds another run, a bad option, a damaged file)."""


def trainer_environment(environment: dict[str, str]) -> dict[str, str]:
    """``environment`` with ``KILLED_TRAINER_WARNINGS`` added to its warnings filters."""
    filters = [environment.get("PYTHONWARNINGS", ""), KILLED_TRAINER_WARNINGS]
    return {**environment, "PYTHONWARNINGS": ",".join(f for f in filters if f)}


def parent_death_signal(signum: int) -> Callable[[], None]:
    """A ``preexec_fn`` for a child of this process: on Linux, it asks for ``signum`` when the
    thread that started the child ends (this process killed, even with SIGKILL); elsewhere it
    does nothing. If this process died before the child made the request, the child gets
    ``signum`` at once.

    ``prctl`` is looked up here, in the parent: between fork and exec, the child of a threaded
    process must not load libraries. Call it in the process that starts the child (for a Ray task,
    on its worker), so that no ctypes object is pickled."""
    if not sys.platform.startswith("linux"):
        return lambda: None
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    parent = os.getpid()

    def request() -> None:
        prctl(_PR_SET_PDEATHSIG, signum)
        if os.getppid() != parent:
            os.kill(os.getpid(), signum)

    return request


def trainer_failure(code: int, log: Path) -> str:
    """Why a trainer failed: the signal that killed it, else the line of its log that says why
    (its last ``error:`` line, else a traceback's exception, else its last line)."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    try:
        with open(log, "rb") as file:
            file.seek(max(0, file.seek(0, os.SEEK_END) - 8192))
            lines = [line.strip() for line in file.read().decode("utf-8", "replace").splitlines()]
    except OSError as error:
        return f"exit {code}, no log ({error})"
    lines = [line for line in lines if line and not line.startswith("#")]
    errors = [line for line in lines if line.startswith("error:")]
    exceptions = [line for line in lines if re.match(r"[\w.]+(Error|Exception|Interrupt)\b", line)]
    return f"exit {code}: " + (errors or exceptions or lines or ["no output"])[-1]
