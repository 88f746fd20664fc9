"""Imports of simulators that print on import, with the printing silenced.

PyBullet writes its build time to the C-level standard error when imported, and
Gymnasium-Robotics a notice about its Adroit environments to ``sys.stderr``: lines that would
stand before every ``error: ...`` of amtc's commands and among every line a user's script prints.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import io
import os
import sys
from types import ModuleType


def _flush_c_stdio() -> None:
    """Flush the C library's buffered output, so none of it lands on the other side of a redirect."""
    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _descriptors_to_devnull(descriptors: tuple[int, ...]):
    """Point the file descriptors at /dev/null for the block (those that cannot be duplicated are
    left as they are), then back."""
    saved = {}
    for descriptor in descriptors:
        with contextlib.suppress(OSError):
            saved[descriptor] = os.dup(descriptor)
    try:
        with open(os.devnull, "w") as devnull:
            for descriptor in saved:
                os.dup2(devnull.fileno(), descriptor)
        yield
    finally:
        _flush_c_stdio()
        for descriptor, copy in saved.items():
            os.dup2(copy, descriptor)
            os.close(copy)


def import_quietly(name: str) -> ModuleType:
    """``importlib.import_module(name)`` with what the import prints, to file descriptors 1 and 2
    or to ``sys.stdout`` / ``sys.stderr``, dropped; errors raised by the import pass through."""
    if name in sys.modules:
        return sys.modules[name]
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, OSError, ValueError):
            stream.flush()
    _flush_c_stdio()
    with _descriptors_to_devnull((1, 2)), contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(io.StringIO()):
        return importlib.import_module(name)
