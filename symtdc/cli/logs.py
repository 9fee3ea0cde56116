"""The command line's view of the library's messages: the ``logging`` module, on stderr.

The library never prints its status lines and takes no ``say``/``progress`` callbacks:
each module logs to ``logging.getLogger(__name__)`` (all under the ``symtdc`` logger), at
INFO for status ("building ...", "writing outputs"), WARNING for what a user should act on.
A single run's own status lines ("building the compiled loop", "running") go to the
``symtdc.simulation.run`` logger at DEBUG, since sweeps, tuning and the benchmarks call a
run thousands of times; ``symtdc simulate`` shows that logger's lines too.
:func:`configure` is the one place that decides how they look on the command line: one
line each on stderr, stamped with the seconds since the command started, and nothing
below WARNING under ``--quiet``. Used as a library, symtdc is silent at INFO unless the
caller configures logging (``logging.basicConfig(level=logging.INFO)``).

Warnings are the other way the library's messages reach stderr. The toolkit prevents the
warnings it knows of where they arise (an overflowing metric is ``inf``, a solver's
inaccurate status goes into the report); :func:`as_tool_notes` is the net under them for
the ``symtdc`` command: any warning left, from numpy, cvxpy, matplotlib or ours, is
printed as ``symtdc: note: <message>``, without the source path and line that Python's
default shows, and each message once.
"""

from __future__ import annotations

import logging
import sys
import time
import warnings
from typing import Any, TextIO

ROOT = "symtdc"


class _Stamped(logging.Formatter):
    """``[  1.23 s] message``: seconds since :func:`configure` was called."""

    def __init__(self, t0: float, stamped: bool) -> None:
        super().__init__()
        self.t0, self.stamped = t0, stamped

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if not self.stamped:
            return msg
        return f"[{time.perf_counter() - self.t0:6.2f} s] {msg}"


class _Stderr(logging.StreamHandler):  # type: ignore[type-arg]
    """A handler on whatever ``sys.stderr`` is at the time of each record (so pytest's
    capture and redirections see it), that never raises on a closed stream."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        try:
            super().emit(record)
        except (OSError, ValueError):  # stderr closed: nothing to tell
            pass


def configure(quiet: bool = False, stamped: bool = True) -> logging.Logger:
    """Send the ``symtdc`` loggers' records to stderr, one line each.

    Parameters
    ----------
    quiet
        Show only warnings and errors (``--quiet``).
    stamped
        Prefix each line with the seconds since this call.
    """
    logger = logging.getLogger(ROOT)
    for old in [h for h in logger.handlers if isinstance(h, _Stderr)]:
        logger.removeHandler(old)
    handler = _Stderr()
    handler.setFormatter(_Stamped(time.perf_counter(), stamped))
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False
    return logger


def as_tool_notes() -> None:
    """Show every later warning as ``symtdc: note: <first line of its message>``."""
    seen: set[str] = set()

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        text = str(message).strip().splitlines()
        note = text[0] if text else category.__name__
        if note in seen:
            return
        seen.add(note)
        stream: Any = file if file is not None else sys.stderr
        try:
            print(f"symtdc: note: {note}", file=stream)
        except (OSError, ValueError):  # stderr closed: nothing to tell
            pass

    warnings.showwarning = show


__all__ = ["ROOT", "as_tool_notes", "configure"]
