"""Files that appear whole or not at all: write beside the target, fsync, then rename.

A reader (or a run killed half way) sees the old file or the new one, never a mix: the
data goes to a temporary file in the target's folder, is flushed to disk, and replaces
the target with :func:`os.replace`, which is atomic within one file system.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kw: object) -> Iterator[IO]:  # type: ignore[type-arg]
    """Open a temporary file that replaces ``path`` when the block ends without error.

    On an error (a full disk, an interrupt) the temporary file is removed and ``path``
    is left as it was. ``mode`` is ``"w"`` or ``"wb"``; ``kw`` goes to :func:`open`.
    A ``path`` that exists and is not a regular file (``/dev/stdout``, a pipe,
    ``/dev/full``) is written in place: it cannot be replaced, only written to.
    """
    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            with open(path, mode, **kw) as fh:  # type: ignore[call-overload]
                yield fh
            return
        with _replacing(path, mode, **kw) as fh:
            yield fh
    except OSError as exc:
        if exc.filename is None:  # a failed write names no file: name the target
            exc.filename = str(path)
        raise


@contextlib.contextmanager
def _replacing(path: Path, mode: str, **kw: object) -> Iterator[IO]:  # type: ignore[type-arg]
    import tempfile  # imported when a file is written, not by every command at start-up

    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give what open() would
        with open(fd, mode, **kw) as fh:  # type: ignore[call-overload]
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_dir(path.parent)


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically (module docstring); returns ``path``."""
    if isinstance(data, bytes):
        with atomic_open(path, "wb") as fh:
            fh.write(data)
    else:
        with atomic_open(path, "w", newline="") as fh:
            fh.write(data)
    return Path(path)


def fsync_dir(folder: str | Path) -> None:
    """Flush a folder's entries (a rename) to disk, where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
