"""Batches of closed-loop runs: grids, CSV cases, Monte Carlo; local cores or Dask.

:func:`run_sweep` validates every case first, compiles the closed-loop step once (with
``compiled``), then runs the cases in batches through the one batch runner,
:func:`run_batch` (which tuning calls too), appending each finished batch to the table,
so an interrupted sweep resumes without redoing finished cases. The backends
(:data:`BACKENDS`) and what each does are in docs/sweeps.md ("How it runs"). A case
gives the same row on every backend: cases never interact inside a batch, and the Monte
Carlo draws happen before dispatch.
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
