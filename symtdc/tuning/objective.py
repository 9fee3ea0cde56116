"""The objective of ``symtdc tune``: a weighted sum of tracking, chatter and peak torque.

Each term is summed over the joints and averaged over the scenarios:

``e_rms``    RMS tracking error over the horizon (rad)
``e_max``    max |e| after the settling time (rad)
``chatter``  RMS of the sample-to-sample torque change (N m)
``tau_peak`` max |τ| (N m)

A peak-torque limit is a constraint, not a term: a candidate whose max |τ| exceeds it in
any scenario is infeasible.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from symtdc._outputs import record
from symtdc.errors import ParameterError

#: term -> what it measures
TERMS: dict[str, str] = {
    "e_rms": "RMS tracking error over the horizon (rad), summed over joints",
    "e_max": "max |e| after the settling time (rad), summed over joints",
    "chatter": "RMS of the sample-to-sample torque change (N m), summed over joints",
    "tau_peak": "max |tau| (N m), summed over joints",
}


@dataclass(frozen=True)
class Objective:
    """Weights of the terms, the settling time of ``e_max`` and the torque limit."""

    weights: Mapping[str, float] = field(default_factory=lambda: {"e_rms": 1.0})
    settle: float = 1.0
    tau_limit: float | None = None

    def __post_init__(self) -> None:
        if not self.weights:
            raise ParameterError("--objective: give at least one TERM=WEIGHT")
        for k, w in self.weights.items():
            if k not in TERMS:
                raise ParameterError(
                    f"--objective: unknown term {k!r}; expected one of {list(TERMS)}"
                )
            if not (math.isfinite(w) and w > 0):
                raise ParameterError(f"--objective {k}: weight must be finite and > 0, got {w}")
        if not (math.isfinite(self.settle) and self.settle >= 0):
            raise ParameterError(f"--settle: expected a time >= 0, got {self.settle}")
        if self.tau_limit is not None and not self.tau_limit > 0:
            raise ParameterError(f"--tau-limit: expected > 0 N m, got {self.tau_limit}")
        object.__setattr__(self, "weights", dict(self.weights))

    @property
    def needs_traces(self) -> bool:
        """``e_max`` after settling needs the trajectory, not only the metrics."""
        return "e_max" in self.weights and self.settle > 0

    def terms(self, scenarios: Sequence[Mapping[str, Sequence[float]]]) -> dict[str, float]:
        """Every term (weighted or not) averaged over the scenarios' metrics."""
        return {t: float(np.mean([np.sum(m[t]) for m in scenarios])) for t in TERMS}

    def value(self, terms: Mapping[str, float]) -> float:
        """The weighted sum."""
        return float(sum(w * terms[k] for k, w in self.weights.items()))

    #: Plain-JSON view
    as_dict = record


def parse_weights(text: str) -> dict[str, float]:
    """``e_rms=1,chatter=1e-4`` into weights."""
    out: dict[str, float] = {}
    for item in text.split(","):
        name, sep, w = item.partition("=")
        if not sep:
            raise ParameterError(f"--objective: expected TERM=WEIGHT,..., got {text!r}")
        try:
            out[name.strip()] = float(w)
        except ValueError:
            raise ParameterError(
                f"--objective {name}: weight must be a number, got {w!r}"
            ) from None
    return out
