"""Batches of closed-loop runs: grids, CSV cases, Monte Carlo; local cores or Dask.

:func:`run_sweep` validates every case first, compiles the closed-loop step once (with
``compiled``), then runs the cases in batches, appending each finished batch to the
table, so an interrupted sweep resumes without redoing finished cases. Where batches
run:

``process`` (default)
    a pool of worker processes, each running whole batches (serially);
``thread``
    one process; each batch is one ``Function.map`` call on CasADi's thread pool;
``serial``
    one process, one thread;
``dask``
    an existing Dask distributed cluster (``scheduler`` address), one task per batch.

A case gives the same row on every backend: cases never interact inside a batch, and
the Monte Carlo draws happen before dispatch. See docs/sweeps.md.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.sweep.runner import Row, prepare, run_batch
from symtdc.sweep.spec import Case
from symtdc.sweep.table import TableWriter, finished_cases, sort_table, summary_plots

#: ``process`` first: measured fastest on this 2-core machine (docs/performance.md)
BACKENDS: tuple[str, ...] = ("process", "thread", "serial", "dask")


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did."""

    table: Path
    ran: int
    skipped: int
    diverged: int
    invalid: int
    seconds: float
    backend: str
    files: list[Path]


def _batches(cases: Sequence[Case], size: int) -> list[list[Case]]:
    return [list(cases[i : i + size]) for i in range(0, len(cases), size)]


class Progress:
    """A one-line progress bar on stderr (a line per 10 % when not a terminal)."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        self.total, self.done, self.diverged = total, 0, 0
        self.enabled = enabled and total > 0
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._last_decile = -1

    def update(self, rows: Sequence[Row]) -> None:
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


def run_sweep(
    base: Experiment,
    cases: Sequence[Case],
    out: str | Path,
    *,
    backend: str = "process",
    workers: int | None = None,
    batch: int = 50,
    scheduler: str | None = None,
    resume: bool = False,
    cache: str | None = None,
    progress: bool = True,
    on_batch: Callable[[list[Row]], None] | None = None,
) -> SweepResult:
    """Run ``cases`` of ``base`` and write ``out/sweep.csv`` plus summary plots.

    Parameters
    ----------
    base
        The experiment every case changes (``compiled=True`` for native code).
    cases
        From :mod:`symtdc.sweep.spec`.
    out
        Output directory.
    backend
        ``process``, ``thread``, ``serial`` or ``dask`` (module docstring).
    workers
        Threads or processes; all cores by default.
    batch
        Cases per batch (one mapped call per chunk of samples).
    scheduler
        Address of a Dask scheduler (``backend="dask"``).
    resume
        Keep the rows already in ``out/sweep.csv`` and run only the other cases.
    cache
        Directory of compiled code.
    progress
        Show a progress bar on stderr.
    on_batch
        Called with the rows of each finished batch.
    """
    t0 = time.perf_counter()
    if backend not in BACKENDS:
        raise ParameterError(
            f"sweep backend: unknown {backend!r}; expected one of {list(BACKENDS)}"
        )
    if backend == "dask" and not scheduler:
        raise ParameterError("sweep: backend 'dask' needs a scheduler address (--scheduler)")
    if batch < 1:
        raise ParameterError(f"sweep batch: expected a positive integer, got {batch}")
    if not cases:
        raise ParameterError("sweep: no cases to run")
    ids = [c.id for c in cases]
    if len(set(ids)) != len(ids):
        raise ParameterError("sweep: case ids repeat")
    workers = workers or os.cpu_count() or 1
    base.resolve()
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    table = outdir / "sweep.csv"
    if table.exists() and not resume:
        raise ParameterError(
            f"sweep: {table} exists; pass --resume to continue it, or choose another --out"
        )
    done = finished_cases(table) if resume else set()
    todo = [c for c in cases if c.id not in done]
    prepare(base, todo[:1])  # builds the loop here, so a bad experiment fails fast
    if base.compiled:  # compile once, here; every worker then hits the cache
        from symtdc.sweep.runner import _loop, _metrics_chunk, experiment_key

        loop, res = _loop(experiment_key(base), base)
        N, K = res.settings.samples, min(res.settings.chunk, res.settings.samples)
        _metrics_chunk(loop, res.settings, K, cache)
        if N % K:
            _metrics_chunk(loop, res.settings, N % K, cache)
    writer = TableWriter(table)
    bar = Progress(len(todo), progress)
    counts = {"diverged": 0, "invalid": 0}

    def finished(rows: list[Row]) -> None:
        writer.append(rows)
        counts["diverged"] += sum(r.status == "diverged" for r in rows)
        counts["invalid"] += sum(r.status.startswith("invalid") for r in rows)
        bar.update(rows)
        if on_batch:
            on_batch(rows)

    batches = _batches(todo, batch)
    if backend in ("thread", "serial"):
        threads = workers if backend == "thread" else 1
        for b in batches:
            finished(run_batch(base, b, cache=cache, threads=threads))
    elif backend == "process":
        with ProcessPoolExecutor(workers) as pool:
            futures = [pool.submit(run_batch, base, b, cache=cache) for b in batches]
            for f in as_completed(futures):
                finished(f.result())
    else:
        from symtdc.sweep.dask_backend import run_on_dask

        run_on_dask(scheduler, base, batches, cache, finished)  # type: ignore[arg-type]
    if table.exists():
        sort_table(table)
    files = [table]
    if table.exists():
        n = base.resolve().params.n
        files += summary_plots(table, outdir, n)
    secs = time.perf_counter() - t0
    meta = {
        "experiment": base.as_dict(),
        "cases": len(cases),
        "ran": len(todo),
        "skipped_as_finished": len(done),
        "diverged": counts["diverged"],
        "invalid": counts["invalid"],
        "backend": backend,
        "workers": workers,
        "batch": batch,
        "seconds": secs,
    }
    (outdir / "sweep.json").write_text(json.dumps(meta, indent=2) + "\n")
    files.append(outdir / "sweep.json")
    return SweepResult(
        table, len(todo), len(done), counts["diverged"], counts["invalid"], secs, backend, files
    )


__all__ = ["BACKENDS", "Case", "Row", "SweepResult", "run_batch", "run_sweep"]
