"""A one-line progress bar for a sweep, on stderr."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from symtdc.sweep.runner import Row


class Progress:
    """A one-line progress bar on stderr (a line per 10 % when not a terminal)."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        self.total, self.done, self.diverged = total, 0, 0
        self.enabled = enabled and total > 0
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._last_decile = -1

    def update(self, rows: Sequence[Row]) -> None:
        """Count a finished batch and redraw."""
        self.done += len(rows)
        self.diverged += sum(r.status == "diverged" for r in rows)
        if not self.enabled:
            return
        frac = self.done / self.total
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else 0.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        line = (
            f"[{bar}] {self.done}/{self.total} cases, {self.diverged} diverged, "
            f"{el:.1f} s, eta {eta:.0f} s"
        )
        if self.tty:
            print("\r" + line, end="" if self.done < self.total else "\n", file=sys.stderr)
        elif int(10 * frac) > self._last_decile:
            self._last_decile = int(10 * frac)
            print(line, file=sys.stderr)
