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
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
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
    """Runs lists of cases on ``process`` (a pool kept open), ``serial`` or ``dask``."""

    def __init__(
        self,
        base: Experiment,
        backend: str = "process",
        workers: int | None = None,
        scheduler: str | None = None,
        settle: float | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ParameterError(
                f"tune backend: unknown {backend!r}; expected one of {list(BACKENDS)}"
            )
        if backend == "dask" and not scheduler:
            raise ParameterError("tune: backend 'dask' needs a scheduler address (--scheduler)")
        self.base, self.backend, self.settle = base, backend, settle
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool: Any = None
        self._client: Any = None
        if backend == "dask":
            from symtdc.sweep.dask_backend import connect

            self._client = connect(scheduler)  # type: ignore[arg-type]
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def run(self, cases: Sequence[Case]) -> list[Score]:
        """Every case once; the result in the order of ``cases``."""
        if not cases:
            return []
        if self.backend == "serial" or (self.backend == "process" and self.workers == 1):
            return score_batch(self.base, cases, self.settle)
        size = -(-len(cases) // self.workers)
        chunks = [list(cases[i : i + size]) for i in range(0, len(cases), size)]
        if self.backend == "process":
            from symtdc.sweep.local import _stop, _worker_init

            if self._pool is None:  # workers ignore Ctrl-C and die with this process
                self._pool = ProcessPoolExecutor(
                    self.workers, initializer=_worker_init, initargs=(os.getpid(),)
                )
            futures = [self._pool.submit(score_batch, self.base, c, self.settle) for c in chunks]
            try:
                results = [f.result() for f in futures]
            except BaseException:  # an interrupt or a failed batch: no worker outlives it
                _stop(self._pool, futures)
                self._pool = None
                raise
        else:
            futures = [
                self._client.submit(score_batch, self.base, c, self.settle, pure=False)
                for c in chunks
            ]
            results = self._client.gather(futures)
        return [s for part in results for s in part]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None
