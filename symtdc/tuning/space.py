"""The search space of ``symtdc tune``: free gains, their bounds and scale.

A free gain is named as in ``--set`` and sweeps: ``beta`` (a scalar), ``KS`` (every joint
the same value: one dimension) or ``KS_2`` (joint 2 alone). Bounds are ``LO:HI``; with
LO > 0 the search runs on log10 of the gain, so that a range over decades is searched
evenly (every gain of the family is positive).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from symtdc.controllers import Gains
from symtdc.errors import ParameterError
from symtdc.options import split_joint
from symtdc.sweep.apply import apply_case
from symtdc.sweep.spec import Case, check_name


@dataclass(frozen=True)
class FreeGain:
    """One dimension of the search: a gain (or one joint of it) and its bounds."""

    name: str
    low: float
    high: float

    @property
    def log(self) -> bool:
        """Searched on log10 (both bounds positive)."""
        return self.low > 0

    def bounds(self) -> tuple[float, float]:
        """Bounds of the search variable."""
        if self.log:
            return math.log10(self.low), math.log10(self.high)
        return self.low, self.high

    def value(self, x: float) -> float:
        """The gain for search variable x."""
        return float(10.0**x) if self.log else float(x)

    def variable(self, value: float) -> float:
        """The search variable of a gain value (clipped into the bounds)."""
        v = min(max(float(value), self.low), self.high)
        return math.log10(v) if self.log else v


def parse_free(texts: Sequence[str], gains: Sequence[str] = ()) -> list[FreeGain]:
    """``NAME=LO:HI`` items (``--free``), in order; a name given twice is an error.

    ``gains``: the controller's gain names, for the example in the messages (one of its
    own gains, not another controller's).
    """
    example = f"{_example_gain(gains)}=1:100"
    out: list[FreeGain] = []
    for text in texts:
        name, sep, rhs = text.partition("=")
        lo_s, sep2, hi_s = rhs.partition(":")
        if not sep or not sep2 or not name.strip():
            raise ParameterError(f"--free: expected NAME=LO:HI such as {example}, got {text!r}")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise ParameterError(f"--free {name}: bounds must be numbers, got {rhs!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
            raise ParameterError(f"--free {name}: expected finite LO < HI, got {lo:g}:{hi:g}")
        if lo < 0:
            raise ParameterError(f"--free {name}: the gains are positive; got LO = {lo:g}")
        if any(f.name == name.strip() for f in out):
            raise ParameterError(f"--free {name}: given twice")
        out.append(FreeGain(name.strip(), lo, hi))
    if not out:
        raise ParameterError(
            f"--free: name at least one gain to tune, e.g. --free {example}"
            + (f"; the controller's gains are {list(gains)}" if gains else "")
        )
    return out


def _example_gain(gains: Sequence[str]) -> str:
    """A gain to name in examples: beta where the controller has it, else its first
    gain other than Mbar."""
    if not gains or "beta" in gains:
        return "beta"
    return next((g for g in gains if g != "Mbar"), gains[0])


@dataclass(frozen=True)
class SearchSpace:
    """The free gains on top of base gains."""

    free: tuple[FreeGain, ...]
    base: Gains

    def __post_init__(self) -> None:
        names = self.base.layout().names
        n = self._n()
        for f in self.free:
            base = split_joint(f.name)[0]
            if base not in names:
                raise ParameterError(
                    f"--free {f.name}: not a gain of this controller; its gains are {list(names)}"
                )
            check_name(f.name, names, n)  # the joint index
        clash = _overlap([f.name for f in self.free])
        if clash:
            raise ParameterError(f"--free: {clash[0]!r} and {clash[1]!r} overlap")

    def _n(self) -> int:
        vals = self.base.values()
        return len(vals["Mbar"]) if "Mbar" in vals else 1

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.free]

    def bounds(self) -> list[tuple[float, float]]:
        return [f.bounds() for f in self.free]

    def changes(self, x: Sequence[float]) -> dict[str, float]:
        """Gain changes (sweep names) of search vector x."""
        return {f.name: f.value(xi) for f, xi in zip(self.free, x, strict=True)}

    def gains(self, x: Sequence[float]) -> Gains:
        """The validated gains of search vector x (raises SymtdcInputError when invalid)."""
        n = self._n()
        from symtdc.params import ArmParams

        return apply_case(Case(0, self.changes(x)), ArmParams.default(n), self.base, n).gains

    def start(self, values: Mapping[str, object] | None = None) -> np.ndarray:
        """The search vector of the base gains (clipped into the bounds)."""
        vals = dict(self.base.values())
        if values:
            vals.update(values)
        out = []
        for f in self.free:
            base, index = check_name(f.name, self.base.layout().names, self._n())
            v = vals[base]
            if isinstance(v, tuple):
                v = v[index] if index is not None else float(np.mean(v))
            out.append(f.variable(float(v)))  # type: ignore[arg-type]
        return np.array(out)


def _overlap(names: list[str]) -> tuple[str, str] | None:
    """``KS`` and ``KS_1`` both free would fight over joint 1."""
    for a in names:
        for b in names:
            if a != b and b.startswith(a + "_") and b[len(a) + 1 :].isdigit():
                return a, b
    return None
