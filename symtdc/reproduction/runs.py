"""The runs of the reproduction, kept whether they finish or diverge.

The three main runs go through :meth:`symtdc.experiment.Experiment.run` (their figures
need every signal); the studies (ablation, Remark 4, noise) run on the sweep machinery,
:func:`symtdc.sweep.run_batch`, grouped by experiment structure.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from symtdc.errors import DivergenceError
from symtdc.experiment import Experiment
from symtdc.simulation import SimulationResult


@dataclass(frozen=True)
class Case:
    """A labelled experiment, optionally with sweep changes on top of it."""

    label: str
    experiment: Experiment
    note: str = ""
    changes: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    """What a case produced: metrics, divergence time, wall time, and signals if kept.

    ``result`` is the full :class:`SimulationResult` of a main run; ``trace`` holds
    ``t, q, dq, tau, qd, e`` of a study case run with traces; ``invalid`` says why a case
    could not run.
    """

    case: Case
    metrics: dict[str, list[float]]
    diverged_at: float | None
    seconds: float
    result: SimulationResult | None = None
    trace: dict[str, np.ndarray] | None = None
    invalid: str | None = None

    @property
    def label(self) -> str:
        return self.case.label

    @property
    def status(self) -> str:
        """``ok``, ``diverged at t = ... s`` or ``not run: ...``."""
        if self.invalid is not None:
            return f"not run: {self.invalid}"
        if self.diverged_at is None:
            return "ok"
        return f"diverged at t = {self.diverged_at:.3f} s"

    def e_max(self) -> list[float]:
        """max |e_i| per joint (over the samples kept)."""
        return list(self.metrics["e_abs_max"])

    def signal(self, name: str) -> np.ndarray:
        """A signal by name from the result or the trace."""
        if self.result is not None:
            return self.result.t if name == "t" else self.result[name]
        if self.trace is None:
            raise KeyError(f"{self.label}: ran without signals")
        return self.trace[name]


def run_case(case: Case) -> Outcome:
    """Run one main case with all its signals; a divergence is an outcome, not an error."""
    t0 = time.perf_counter()
    try:
        result = case.experiment.run()
        diverged = None
    except DivergenceError as exc:
        result, diverged = exc.result, exc.time
    return Outcome(case, result.metrics, diverged, time.perf_counter() - t0, result=result)


def run_study(cases: Sequence[Case], traces: bool = False) -> list[Outcome]:
    """Run study cases on the sweep machinery: one batch per experiment structure."""
    from symtdc.sweep import run_batch
    from symtdc.sweep.spec import Case as SweepCase

    groups: dict[str, list[int]] = {}  # by the experiment's text: it holds a dict, no hash
    for i, c in enumerate(cases):
        groups.setdefault(repr(c.experiment), []).append(i)
    outcomes: dict[int, Outcome] = {}
    for idx in groups.values():
        t0 = time.perf_counter()
        batch = [SweepCase(i, dict(cases[i].changes)) for i in idx]
        rows = run_batch(cases[idx[0]].experiment, batch, traces=traces)
        each = (time.perf_counter() - t0) / len(idx)
        for i, row in zip(idx, rows, strict=True):
            invalid = row.status[len("invalid: ") :] if row.status.startswith("invalid") else None
            outcomes[i] = Outcome(
                cases[i], row.metrics, row.diverged_at, each, trace=row.trace, invalid=invalid
            )
    return [outcomes[i] for i in range(len(cases))]
