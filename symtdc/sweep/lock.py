"""One writer per output folder: an exclusive lock, and a note of who holds it.

The lock is an OS file lock (:mod:`filelock`) on ``.sweep.lock`` in the folder; the
operating system releases it when the holder exits, even on ``kill -9``, so a crashed
sweep never leaves the folder locked. The holder writes its pid, host, command and start
time to ``.sweep.lock.json`` so that a second writer can say whom it is waiting for.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from filelock import FileLock, Timeout

from symtdc._outputs import write_atomic
from symtdc.errors import ParameterError

LOCK_NAME = ".sweep.lock"
HOLDER_NAME = ".sweep.lock.json"


def holder(folder: Path) -> str:
    """Who holds the lock of ``folder``, as the holder wrote it (or ``unknown``)."""
    try:
        info = json.loads((folder / HOLDER_NAME).read_text())
        return f"pid {info['pid']} on {info['host']}, started {info['started']}: {info['command']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "holder unknown"


@contextlib.contextmanager
def folder_lock(folder: Path, label: str = "sweep") -> Iterator[None]:
    """Hold the exclusive lock of ``folder`` for the block (``label``: the command, as
    ``sweep`` or ``tune``, named in the error).

    Raises
    ------
    ParameterError
        At once, naming the holder, when another process holds it.
    """
    lock = FileLock(folder / LOCK_NAME)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise ParameterError(
            f"{label}: {folder} is in use by another {label} ({holder(folder)}); wait for it "
            "to finish or choose another --out"
        ) from None
    except OSError as exc:
        raise ParameterError(f"{label}: cannot lock {folder} ({exc.strerror})") from None
    note = folder / HOLDER_NAME
    try:
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": shlex.join(sys.argv),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        write_atomic(note, json.dumps(info) + "\n")
        yield
    finally:
        with contextlib.suppress(OSError):
            note.unlink()
        lock.release()
