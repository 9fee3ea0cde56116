"""Run a generation of candidates × scenarios as batches of the sweep machinery.

:func:`score_batch` is what a worker runs: :func:`symtdc.sweep.run_batch` on its cases,
reduced to the tuning metrics (with ``e_max`` after the settling time from the trace
when the objective needs it), so only a few numbers per case travel back. The
:class:`Evaluator` keeps one pool of processes (or a Dask client) for the whole tuning
run, so each worker builds the closed loop once.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from symtdc.experiment import Experiment
from symtdc.sweep.local import Workers, check_backend
from symtdc.sweep.runner import run_batch
from symtdc.sweep.spec import Case

BACKENDS: tuple[str, ...] = ("process", "serial", "dask")


@dataclass(frozen=True)
class Score:
    """The outcome of one case, as the tuner needs it."""

    case: int
    status: str
    diverged_at: float | None
    metrics: dict[str, list[float]]


def score_batch(base: Experiment, cases: Sequence[Case], settle: float | None) -> list[Score]:
    """Run ``cases`` of ``base``; ``settle`` (s): compute ``e_max`` after it from traces."""
    rows = run_batch(base, cases, traces=settle is not None)
    out = []
    for r in rows:
        m = r.metrics
        metrics = {
            "e_rms": list(m["e_rms"]),
            "chatter": list(m["tau_chatter"]),
            "tau_peak": list(m["tau_abs_max"]),
            "e_max": list(m["e_abs_max"]),
        }
        if settle is not None and r.trace is not None:
            t, e = r.trace["t"], r.trace["e"]
            late = np.abs(e[t >= settle]) if np.any(t >= settle) else np.abs(e[-1:])
            metrics["e_max"] = late.max(axis=0).tolist() if late.size else metrics["e_max"]
        out.append(Score(r.case, r.status, r.diverged_at, metrics))
    return out


class Evaluator:
    """Runs lists of cases on ``process`` (a pool kept open), ``serial`` or ``dask``
    (:class:`symtdc.sweep.local.Workers`, as sweeps do)."""

    def __init__(
        self,
        base: Experiment,
        backend: str = "process",
        workers: int | None = None,
        scheduler: str | None = None,
        settle: float | None = None,
    ) -> None:
        check_backend("tune", backend, BACKENDS, scheduler)
        self.base, self.settle = base, settle
        count = max(1, workers or os.cpu_count() or 1)
        if backend == "process" and count == 1:
            backend = "serial"
        self.pool = Workers(backend, count, scheduler)

    def run(self, cases: Sequence[Case]) -> list[Score]:
        """Every case once; the result in the order of ``cases``."""
        if not cases:
            return []
        size = -(-len(cases) // (1 if self.pool.backend == "serial" else self.pool.workers))
        calls = [(self.base, list(cases[i : i + size]), self.settle)
                 for i in range(0, len(cases), size)]  # fmt: skip
        return [s for part in self.pool.run(score_batch, calls) for s in part]

    def close(self) -> None:
        self.pool.close()
