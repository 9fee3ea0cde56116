"""A whole sweep into one folder: check, lock, resume, run batches, keep every finished one.

:func:`run_sweep` does, in order:

1. validate the options and the experiment (no CasADi work yet), and the folder;
2. take the folder's exclusive lock (:mod:`symtdc.sweep.lock`);
3. on ``resume``, compare the stored fingerprint (:mod:`symtdc.sweep.fingerprint`) with
   this sweep's and every finished row with the case of its id, refusing on any
   difference; drop torn rows (:mod:`symtdc.sweep.table`);
4. build (and with ``compiled``, compile) the closed loop once;
5. run the remaining cases in batches, appending each finished batch to the table;
6. sort the table (atomic rewrite), plot (on request), write ``sweep.json``.

An interrupt (Ctrl-C, SIGTERM) at any point stops the workers and raises
:class:`SweepInterrupted`, with every finished batch on disk. How a batch is computed
(:func:`symtdc.sweep.runner.run_batch`) is not this module's business.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from symtdc._outputs import check_output_dir, write_atomic
from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.sweep.fingerprint import differences, fingerprint, step_hash
from symtdc.sweep.local import Interrupts, Workers, check_backend
from symtdc.sweep.lock import folder_lock
from symtdc.sweep.runner import Row, _loop, compile_loop, run_batch
from symtdc.sweep.spec import Case
from symtdc.sweep.table import (
    HEAD,
    Table,
    TableWriter,
    change_columns,
    metric_columns,
    read_table,
    repair,
    summary_plots,
)

#: ``auto`` picks ``thread`` for a compiled experiment (each case in the C loop, the GIL
#: released) and ``process`` otherwise (docs/performance.md)
BACKENDS: tuple[str, ...] = ("auto", "process", "thread", "serial", "dask")
#: a Dask address: ``tcp://host:port`` (or tls, ucx, inproc, ws, wss), or ``host:port``
_ADDRESS = re.compile(r"^((tcp|tls|ucx|ws|wss)://[^\s/]+:\d+|inproc://\S+|[\w.\-]+:\d+)$")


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


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C or SIGTERM; ``saved`` of ``total`` cases are in the table."""

    def __init__(self, saved: int, total: int, table: Path) -> None:
        super().__init__(f"interrupted: {saved} of {total} cases saved; rerun with --resume")
        self.saved, self.total, self.table = saved, total, table

    def __str__(self) -> str:
        return str(self.args[0])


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


def check_options(
    backend: str, workers: int | None, batch: int, scheduler: str | None, cases: Sequence[Case]
) -> None:
    """The sweep's own options and its cases (cheap; before any work)."""
    check_backend("sweep", backend, BACKENDS, scheduler)
    if scheduler is not None and not _ADDRESS.match(str(scheduler)):
        raise ParameterError(
            f"--scheduler: {scheduler!r} is not a Dask scheduler address; expected "
            "tcp://HOST:PORT (or tls://, ucx://, inproc://) or HOST:PORT"
        )
    if isinstance(workers, bool) or (workers is not None and not (int(workers) == workers >= 1)):
        raise ParameterError(f"--workers: expected a positive integer, got {workers!r}")
    if isinstance(batch, bool) or int(batch) != batch or batch < 1:
        raise ParameterError(f"--batch: expected a positive integer, got {batch!r}")
    if not cases:
        raise ParameterError("sweep: no cases to run")
    ids = [c.id for c in cases]
    if len(set(ids)) != len(ids):
        raise ParameterError("sweep: case ids repeat")


def _same_cell(cell: str, value: Any) -> bool:
    try:
        return float(cell) == float(value)
    except (TypeError, ValueError):
        return cell == str(value)


def check_rows(table: Table, cases: Sequence[Case], path: Path, n: int) -> None:
    """Every finished row must be the case of its id in this sweep (same changes).

    Raises
    ------
    ParameterError
        Naming the first case that differs, or the rows of cases this sweep lacks.
    """
    by_id = {c.id: c for c in cases}
    foreign = sorted(set(table.rows) - set(by_id))
    if foreign:
        shown = ", ".join(map(str, foreign[:5])) + (" ..." if len(foreign) > 5 else "")
        raise ParameterError(
            f"--resume: {path} holds cases this sweep does not have (ids {shown}); "
            "resume with the same cases, or choose another --out"
        )
    fixed = set(HEAD) | set(metric_columns(n))
    for cid, row in sorted(table.rows.items()):
        want = change_columns(by_id[cid].changes)
        for col in sorted((set(row) - fixed) | set(want)):
            cell, value = row.get(col, ""), want.get(col)
            same = cell == "" if value is None else (cell != "" and _same_cell(cell, value))
            if not same:
                there = cell if cell != "" else "unset"
                here = "unset" if value is None else value
                raise ParameterError(
                    f"--resume: case {cid} in {path} has {col} = {there}, this sweep's case "
                    f"{cid} has {col} = {here}; resume with the same cases, or choose "
                    "another --out"
                )


def _refuse_other(table: Path, diffs: list[str]) -> ParameterError:
    shown = "; ".join(diffs[:4]) + (f"; and {len(diffs) - 4} more" if len(diffs) > 4 else "")
    return ParameterError(
        f"--resume: {table} was written by another experiment ({shown}); rerun with the "
        "same options, or choose another --out"
    )


def run_sweep(
    base: Experiment,
    cases: Sequence[Case],
    out: str | Path,
    *,
    backend: str = "auto",
    workers: int | None = None,
    batch: int = 50,
    scheduler: str | None = None,
    resume: bool = False,
    cache: str | None = None,
    progress: bool = True,
    on_batch: Callable[[list[Row]], None] | None = None,
    plots: bool = False,
) -> SweepResult:
    """Run ``cases`` of ``base`` and write ``out/sweep.csv`` (summary plots on request).

    Parameters
    ----------
    base
        The experiment every case changes (``compiled=True`` for native code).
    cases
        From :mod:`symtdc.sweep.spec`.
    out
        Output directory.
    backend
        ``auto``, ``process``, ``thread``, ``serial`` or ``dask`` (:mod:`symtdc.sweep`).
    workers
        Threads or processes; all cores by default.
    batch
        Cases per batch (one mapped call per chunk of samples).
    scheduler
        Address of a Dask scheduler (``backend="dask"``).
    resume
        Keep the rows already in ``out/sweep.csv`` and run only the other cases; the
        table must come from the same experiment and cases.
    cache
        Directory of compiled code.
    progress
        Show a progress bar on stderr.
    on_batch
        Called with the rows of each finished batch, after they are on disk.
    plots
        Also write ``sweep_hist.png`` and ``sweep_worst.png``, once, at the end.

    Raises
    ------
    ParameterError
        Bad options, a folder that cannot be written or is in use, or a ``resume``
        against another experiment; before any run.
    SweepInterrupted
        On Ctrl-C or SIGTERM, with every finished batch saved.
    """
    t0 = time.perf_counter()
    check_options(backend, workers, batch, scheduler, cases)
    if backend == "auto":
        backend = (
            "thread"
            if base.settings.compiled and base.settings.integrator.name == "rk"
            else "process"
        )
    workers = workers or os.cpu_count() or 1
    resolved = base.resolve()
    if not base.plant.mujoco:
        um = sorted({k for c in cases for k in c.changes if k.startswith("unmodeled_")})
        if um:
            raise ParameterError(f"sweep {', '.join(um)}: apply with --plant mujoco only")
    outdir = check_output_dir("sweep --out", out)
    if base.settings.compiled and cache is not None:
        check_output_dir("--cache-dir", cache)
    path, meta_path = outdir / "sweep.csv", outdir / "sweep.json"
    with folder_lock(outdir), Interrupts() as irq:
        fp = fingerprint(base, resolved)
        try:
            stored, table = _check_resume(path, meta_path, fp, cases, resume, resolved.params.n)
            todo = [c for c in cases if c.id not in table.rows]
            fp["step"] = step_hash(_loop(base)[0].step)  # built here: a bad one fails fast
            theirs = stored["fingerprint"].get("step") if stored is not None else None
            if theirs is not None and theirs != fp["step"]:
                raise _refuse_other(
                    path, ["the closed-loop step (model, controller or symtdc code) differs"]
                )
            if table.dropped or (path.exists() and not table.rows and not table.header):
                with irq.critical():
                    repair(path, table)
            _write_meta(meta_path, fp, irq, state="running", cases=len(cases))
            compile_loop(base, cache)  # once, here; every worker then finds it in the cache
            writer = TableWriter(path, table)
            bar = Progress(len(todo), progress)
            counts = {"diverged": 0, "invalid": 0}

            def finished(rows: list[Row]) -> None:
                with irq.critical():
                    writer.append(rows)
                counts["diverged"] += sum(r.status == "diverged" for r in rows)
                counts["invalid"] += sum(r.status.startswith("invalid") for r in rows)
                bar.update(rows)
                if on_batch:
                    on_batch(rows)

            threads = workers if backend == "thread" else 1
            run = functools.partial(run_batch, cache=cache, threads=threads)
            batches = [(base, todo[i : i + batch]) for i in range(0, len(todo), batch)]
            with Workers(backend, workers, scheduler) as pool:
                pool.run(run, batches, finished)
            with irq.critical():
                writer.finish()
            files = [path]
            if plots and path.exists():
                files += summary_plots(path, outdir, resolved.params.n)
            secs = time.perf_counter() - t0
            _write_meta(
                meta_path, fp, irq, state="complete", experiment=base.as_dict(),
                cases=len(cases), ran=len(todo), skipped_as_finished=len(table.rows),
                diverged=counts["diverged"], invalid=counts["invalid"], backend=backend,
                workers=workers, batch=batch, seconds=secs,
            )  # fmt: skip
            return SweepResult(path, len(todo), len(table.rows), counts["diverged"],
                               counts["invalid"], secs, backend, [*files, meta_path])  # fmt: skip
        except OSError as exc:  # a full disk: the table is whole up to its last row
            if exc.filename is None:
                exc.filename = str(path)
            why = f"cannot write {exc.filename}: {exc.strerror or exc}"
            with contextlib.suppress(OSError):  # the disk may refuse this too
                _write_meta(meta_path, fp, irq, state="failed", cases=len(cases), error=why)
            raise
        except KeyboardInterrupt:
            with irq.critical():
                saved = read_table(path)
                if saved.rows:
                    repair(path, saved)  # sorted, whole rows only
                _write_meta(meta_path, fp, irq, state="interrupted")
            raise SweepInterrupted(len(saved.rows), len(cases), path) from None


def _check_resume(
    path: Path,
    meta_path: Path,
    fp: Mapping[str, Any],
    cases: Sequence[Case],
    resume: bool,
    n: int,
) -> tuple[Mapping[str, Any] | None, Table]:
    """The stored metadata and the table's whole rows, once they are known to be this
    sweep's; refuses (ParameterError) otherwise, leaving the folder untouched."""
    if path.exists() and not resume:
        raise ParameterError(
            f"sweep: {path} exists; pass --resume to continue it, or choose another --out"
        )
    if not path.exists():
        return None, Table()
    try:
        stored = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        stored = None
    if not (isinstance(stored, dict) and isinstance(stored.get("fingerprint"), dict)):
        raise ParameterError(
            f"--resume: {meta_path} is missing or unreadable, so {path} cannot be "
            "checked to come from this experiment; choose another --out"
        )
    theirs = {k: v for k, v in stored["fingerprint"].items() if k != "step"}
    if diffs := differences(fp, theirs):
        raise _refuse_other(path, diffs)
    table = read_table(path)
    check_rows(table, cases, path, n)
    return stored, table


def _write_meta(path: Path, fp: Mapping[str, Any], irq: Interrupts, **meta: Any) -> None:
    """Write ``sweep.json``: the fingerprint and ``meta``; only once the fingerprint is
    this sweep's whole one (with its step hash), else a stored one stays as it was."""
    if "step" in fp:
        with irq.critical():
            write_atomic(path, json.dumps({"fingerprint": fp, **meta}, indent=2) + "\n")
