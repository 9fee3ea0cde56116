"""Warnings that reach the command line are shown as the tool's own one-line notes.

The toolkit prevents the warnings it knows of where they arise (an overflowing metric is
``inf``, a solver's inaccurate status goes into the report); :func:`as_tool_notes` is the
net under them for the ``symtdc`` command: any warning left, from numpy, cvxpy,
matplotlib or ours, is printed as ``symtdc: note: <message>``, without the source path
and line that Python's default shows, and each message once.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any, TextIO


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


__all__ = ["as_tool_notes"]
