"""Atomic file writes: a temporary file beside the target, fsync, then :func:`os.replace`.

Every file cutforce writes (traces, stage files, friction maps, figures, reports) goes through
:func:`atomic_write`, so an interrupted or failing write never leaves a half-written file and
never damages an existing one.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import IO


class AtomicTarget:
    """A file written under a temporary name beside its target, renamed when complete.

    For writers that fill a file over many calls (streamed outputs): write to :attr:`tmp`,
    then :meth:`commit` (fsync and rename) or :meth:`discard` (remove the temporary file).

    Parameters
    ----------
    path : path-like
        Target file. Its directory must exist.

    Raises
    ------
    FileNotFoundError
        If the target's directory does not exist.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        directory = self.path.parent
        if not directory.is_dir():
            raise FileNotFoundError(f"{self.path}: directory {str(directory)!r} does not exist")
        # same directory, so os.replace is a rename within one file system (atomic on POSIX)
        self.tmp = directory / f".{self.path.name}.{uuid.uuid4().hex[:12]}.tmp"

    def commit(self) -> Path:
        """Flush the temporary file to disk and rename it to the target; return the target."""
        try:
            fd = os.open(self.tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise
        return self.path

    def discard(self) -> None:
        """Remove the temporary file (if it exists)."""
        with contextlib.suppress(OSError):
            self.tmp.unlink()


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write`` on a temporary binary file next to ``path``, then rename it to ``path``.

    Parameters
    ----------
    path : path-like
        Target file. Its directory must exist.
    write : callable
        Writes the content to the open binary file it is given.

    Returns
    -------
    Path
        The target.

    Raises
    ------
    FileNotFoundError
        If the target's directory does not exist.
    """
    target = AtomicTarget(path)
    try:
        with open(target.tmp, "xb") as fh:
            write(fh)
    except BaseException:
        target.discard()
        raise
    return target.commit()


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`atomic_write`."""
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
