"""Limits on what one run may cost, checked before any work; each can be raised.

An input a user can type in a few characters (``--links 100``, ``--delay-steps 100000``,
``--time 1e6``) can ask for hours of symbolic work or more memory than the machine has.
Each such cost is estimated from the inputs and refused above a limit, with a message
naming the estimate, the limit and the environment variable that raises it. The
estimates come from measurements on the development machine (docs/performance.md and
docs/simulation.md, "Limits"); they are meant to be right within a factor of two, not
exact.

======================  ===========================  ==========  ============================
limit                   environment variable         default     estimate
======================  ===========================  ==========  ============================
symbolic build time     SYMTDC_MAX_BUILD_S           60 s        0.45 s x (n / 12)^2.7
delay-line entries d n  SYMTDC_MAX_DELAY_ENTRIES     1024        ~1 MB and ~20 ms build each
kept samples            SYMTDC_MAX_KEPT_MB           2048 MB     16 (16 n + 1) B per sample
======================  ===========================  ==========  ============================
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from symtdc.errors import ParameterError


@dataclass(frozen=True)
class Limit:
    """One limit: its default, and the environment variable that overrides it."""

    name: str
    env: str
    default: float
    unit: str

    def value(self) -> float:
        """The limit in force (the environment's, if set to a positive number)."""
        text = os.environ.get(self.env)
        if text is None:
            return self.default
        try:
            x = float(text)
        except ValueError:
            raise ParameterError(f"{self.env}: expected a number, got {text!r}") from None
        if not x > 0:
            raise ParameterError(f"{self.env}: expected a positive number, got {text!r}")
        return x

    def how_to_raise(self) -> str:
        """The phrase that tells a user how to lift the limit."""
        return f"set {self.env} to raise the limit of {self.value():g} {self.unit}"


#: every limit, declared once
LIMITS: dict[str, Limit] = {
    "build": Limit("symbolic build time", "SYMTDC_MAX_BUILD_S", 60.0, "s"),
    "delay": Limit("delay-line entries", "SYMTDC_MAX_DELAY_ENTRIES", 1024.0, "entries"),
    "kept": Limit("memory of kept samples", "SYMTDC_MAX_KEPT_MB", 2048.0, "MB"),
}


def build_seconds(n: int) -> float:
    """Estimated symbolic build time (s) of an n-link Lagrange closed loop.

    Fitted to the closed-form arm (docs/models.md) with the controller's and the
    metrics' steps built: 0.42 s measured at n = 12, 1.5 s at n = 20, 2.7 s at n = 24
    (estimated 0.45, 1.8, 2.9 s), growing as n^2.7.
    """
    return 0.45 * (n / 12.0) ** 2.7


def check_build(n: int) -> None:
    """Refuse an arm whose closed loop would take too long to build."""
    limit = LIMITS["build"]
    est = build_seconds(n)
    if est > limit.value():
        largest = math.floor(12.0 * (limit.value() / 0.45) ** (1 / 2.7))
        raise ParameterError(
            f"links: n = {n} would take about {_duration(est)} to build symbolically "
            f"(estimated 0.45 s x (n/12)^2.7; n <= {largest} builds within "
            f"{limit.value():g} s); {limit.how_to_raise()}"
        )


def check_delay(delay_steps: int, n: int, samples: int, h: float) -> None:
    """Refuse a delay longer than the horizon, or a delay line too large to build."""
    if delay_steps > samples:
        raise ParameterError(
            f"delay_steps (--delay-steps): L = d h = {delay_steps * h:g} s is longer than "
            f"the horizon {samples * h:g} s ({samples} samples); the estimate would never "
            "see a delayed sample"
        )
    limit = LIMITS["delay"]
    entries = delay_steps * n
    if entries > limit.value():
        raise ParameterError(
            f"delay_steps (--delay-steps): d = {delay_steps} keeps d x n = {entries} past "
            f"samples in the controller's state (about 1 MB of memory and 20 ms of build "
            f"each); for a longer delay L = d h use a larger --step, or "
            f"{limit.how_to_raise()}"
        )


def kept_bytes(samples: int, log_every: int, n: int) -> int:
    """Estimated peak memory (bytes) of the samples a run keeps.

    A kept sample holds every logged signal as float64: at most 16 n + 1 numbers (the
    velocity-free controller logs 14.5 n), twice while the chunks are joined.
    """
    kept = math.ceil(samples / log_every)
    return kept * 8 * (16 * n + 1) * 2


def check_kept(samples: int, log_every: int, n: int, h: float) -> None:
    """Refuse a run whose kept samples would not fit, naming the ``--log-every`` that does."""
    limit = LIMITS["kept"]
    est = kept_bytes(samples, log_every, n)
    cap = limit.value() * 2**20
    if est > cap:
        need = math.ceil(log_every * est / cap)
        raise ParameterError(
            f"time: {samples * h:g} s keeps {math.ceil(samples / log_every)} samples, about "
            f"{_size(est)} of memory (limit {limit.value():g} MB); keep fewer with "
            f"--log-every {need} or more, or {limit.how_to_raise()}"
        )


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.0f} h"


def _size(b: float) -> str:
    return f"{b / 2**30:.1f} GB" if b >= 2**30 else f"{b / 2**20:.0f} MB"
