"""Batches of closed-loop runs: grids, CSV cases, Monte Carlo; local cores or Dask.

:func:`run_sweep` validates every case first, compiles the closed-loop step once (with
``compiled``), then runs the cases in batches, appending each finished batch to the
table, so an interrupted sweep resumes without redoing finished cases. Where batches
run:

``auto`` (default)
    ``thread`` for a compiled experiment, ``process`` otherwise;
``process``
    a pool of worker processes, each running whole batches (serially);
``thread``
    one process; with ``compiled``, the cases of a batch run on a thread pool, each in
    the C loop of single runs, which releases the GIL; otherwise each batch is one
    ``Function.map`` call on CasADi's thread pool;
``serial``
    one process, one thread;
``dask``
    an existing Dask distributed cluster (``scheduler`` address), one task per batch.

A case gives the same row on every backend: cases never interact inside a batch, and
the Monte Carlo draws happen before dispatch. The table survives kills, interrupts and
a second writer (:mod:`symtdc.sweep.driver`, docs/sweeps.md).
"""

from __future__ import annotations

from symtdc.sweep.driver import BACKENDS, SweepInterrupted, SweepResult, run_sweep
from symtdc.sweep.runner import Row, run_batch
from symtdc.sweep.spec import Case

__all__ = [
    "BACKENDS",
    "Case",
    "Row",
    "SweepInterrupted",
    "SweepResult",
    "run_batch",
    "run_sweep",
]
