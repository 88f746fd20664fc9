"""Crash-safe writes: a reader sees the old file or the new one, never a torn one.

Files are created with the mode the umask allows (as ``open`` would), not the 0600 of
``tempfile``. A failed write raises :class:`WriteError`, which names the file and the cause
("No space left on device", "Read-only file system", ...), and leaves the old file as it was.
"""

from __future__ import annotations

import hashlib
import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any

CHECKSUM_SUFFIX = ".sha256"
"""A checksummed file ``name`` has its SHA-256 in ``name.sha256``, in ``sha256sum`` format."""


class UserError(Exception):
    """A problem the user can fix: a path, a run folder, a checkpoint, the disk.

    The command lines print it as ``error: ...`` and exit 2; any other exception is a bug and
    keeps its traceback.
    """


class WriteError(UserError, OSError):
    """A file could not be written (disk full, read-only place, a file where a folder should be)."""


def write_error(path: Path, error: OSError) -> WriteError:
    """A :class:`WriteError` for ``path`` with the OS's reason, e.g. "No space left on device"."""
    written = WriteError(f"cannot write {path}: {error.strerror or error}")
    written.errno = error.errno
    return written


def fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX; a no-op where folders cannot be opened)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temp_name(path: Path) -> str:
    """The name pattern of ``path``'s temp files: ``.{name}.{random}.tmp`` in the same folder."""
    return f".{path.name}.{secrets.token_hex(4)}.tmp"


def _create_temp(path: Path):
    """A new temp file next to ``path``, opened for binary writing with the umask's mode."""
    while True:
        tmp = path.parent / temp_name(path)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
        except FileExistsError:
            continue
        return tmp, os.fdopen(fd, "wb")


class _RecordingWriter:
    """A file's ``write`` that keeps the first ``OSError``: torch reports a failed write as
    "enforce fail at inline_container.cc", which hides the reason (e.g. the disk is full)."""

    def __init__(self, file):
        self._file = file
        self.error: OSError | None = None

    def write(self, data) -> int:
        try:
            return self._file.write(data)
        except OSError as error:
            self.error = self.error or error
            raise

    def flush(self) -> None:
        self._file.flush()


def _write_temp(path: Path, write: Callable[[Any], None]) -> Path:
    """Write ``path``'s new content into a synced temp file next to it; return the temp file.
    On failure the temp file is removed and an ``OSError`` becomes a :class:`WriteError`."""
    try:
        tmp, handle = _create_temp(path)
    except OSError as error:
        raise write_error(path, error) from error
    writer = _RecordingWriter(handle)
    try:
        with handle:
            write(writer)
            handle.flush()
            os.fsync(handle.fileno())
    except BaseException as error:
        tmp.unlink(missing_ok=True)
        cause = writer.error or (error if isinstance(error, OSError) else None)
        if cause is not None:
            raise write_error(path, cause) from error
        raise
    return tmp


def _replace(tmp: Path, path: Path) -> None:
    try:
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise write_error(path, error) from error


def _atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """Call ``write(binary_file)`` on a temp file next to ``path``, then replace ``path`` by it.
    If anything fails, ``path`` keeps its old content and the temp file is removed."""
    path = Path(path)
    _replace(_write_temp(path, write), path)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never a part."""
    _atomic_write(Path(path), lambda f: f.write(data))


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` that never leaves a torn checkpoint: a failed save keeps the old file."""
    import torch

    _atomic_write(Path(path), lambda f: torch.save(obj, f))


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def checksum_path(path: Path) -> Path:
    return path.with_name(path.name + CHECKSUM_SUFFIX)


def atomic_torch_save_checksummed(obj: Any, path: str | Path) -> None:
    """:func:`atomic_torch_save` plus ``path.sha256``, written before ``path`` appears.

    So a file never stands without its checksum; a crash between the two renames leaves a
    checksum that does not match the old file, which :func:`verify_checksum` then refuses.
    """
    import torch

    path = Path(path)
    tmp = _write_temp(path, lambda f: torch.save(obj, f))
    try:
        line = f"{sha256_of(tmp)}  {path.name}\n".encode()
        atomic_write_bytes(checksum_path(path), line)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _replace(tmp, path)


class ChecksumError(UserError, ValueError):
    """A file does not match its checksum, or has none."""


def verify_checksum(path: str | Path) -> None:
    """Raise :class:`ChecksumError` naming ``path`` unless it matches ``path.sha256``."""
    path = Path(path)
    sidecar = checksum_path(path)
    try:
        expected = sidecar.read_text(encoding="utf-8").split()[0]
    except (OSError, UnicodeDecodeError, IndexError) as error:
        raise ChecksumError(f"{path} has no readable checksum file {sidecar.name}") from error
    actual = sha256_of(path)
    if actual != expected:
        raise ChecksumError(f"{path} does not match its checksum (corrupt or changed since it was written)")
