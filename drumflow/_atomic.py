"""Atomic file output shared by every stage that finishes a file (io, plots, sweep).

A finished file is written to a temporary sibling ``.NAME.tmp-PID``, fsynced, and renamed onto
its name (``os.replace``), then the directory is fsynced: a kill at any moment leaves the old
file (or none) or the complete new one, never a half-file (docs/formats.md).  No drumflow stage
is imported here, so the plots can use it without pulling in ``drumflow.io``.
"""

from __future__ import annotations

import os
from pathlib import Path

from .types import DrumflowError

__all__ = ["temp_sibling", "fsync_path", "commit", "atomic_output", "write_text_atomic"]


def temp_sibling(path: Path) -> Path:
    """A temporary file name next to ``path`` (same filesystem, for os.replace)."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def fsync_path(path, *, directory: bool = False) -> None:
    """Flush a file's (or a directory's) data and metadata to the disk.

    A directory is synced so that a rename in it survives a crash of the machine;
    filesystems that cannot sync a directory are let be.
    """
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


def commit(tmp, path) -> Path:
    """Move a finished temporary file onto ``path`` atomically: fsync it, rename it, fsync the directory.

    A kill at any moment leaves either the previous ``path`` (or none) or the complete new one.
    """
    from ._faults import hit

    tmp, path = Path(tmp), Path(path)
    fsync_path(tmp)
    hit("rename")
    os.replace(tmp, path)
    fsync_path(path.parent, directory=True)
    return path


class atomic_output:
    """``with atomic_output(path) as tmp:`` write ``tmp``; on success it replaces ``path`` (see :func:`commit`).

    On an exception the temporary file is removed and ``path`` is left as it was.  The
    temporary name is ``.NAME.tmp-PID`` in the same directory; a process killed while
    writing leaves that hidden file behind, never a partial ``path``.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.tmp = temp_sibling(self.path)

    def __enter__(self) -> Path:
        _unlink(self.tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                try:
                    commit(self.tmp, self.path)
                except OSError as err:
                    raise DrumflowError(f"{self.path}: cannot write the file ({err.strerror or err})") from None
        finally:
            _unlink(self.tmp)


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    except OSError:
        pass


def write_text_atomic(path, text: str) -> Path:
    """Write a text file atomically (temporary sibling, fsync, rename)."""
    with atomic_output(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    return Path(path)
