"""``symtdc sweep`` and ``symtdc bench``: batches of runs and the benchmark suite."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from symtdc.cli.args import add_experiment_arguments, experiment_and_file, folder
from symtdc.cli.main import EXIT_INTERRUPTED
from symtdc.errors import SymtdcInputError
from symtdc.experiment import Resolved

if TYPE_CHECKING:
    from symtdc.sweep.spec import Case

SWEEP_EPILOG = (
    "Cases: --grid NAME=V1,V2,... (repeatable; every combination), --cases FILE.csv (one "
    "row per case, columns named like the --grid names), or --monte-carlo FILE.json "
    "(docs/sweeps.md). Names: gains by symbol, arm parameters, q0, dq0, payload, seed, "
    "noise_std, encoder_counts, reference (CSV), or NAME_i for joint i. --resume continues "
    "the same sweep only (same experiment and cases; anything else is refused); one sweep "
    "writes into a folder at a time. Exit codes: 0 done (diverged cases are rows marked "
    "diverged), 2 bad input, 1 a run failed, 130 interrupted (finished batches kept)."
)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``sweep`` and ``bench`` on the top-level parser."""
    sw = sub.add_parser(
        "sweep",
        help="many closed-loop runs over a grid, a CSV of cases or a Monte Carlo spec",
        description="Runs cases of one experiment in batches on all cores (or a Dask "
        "cluster), writing out/sweep.csv (one row per case with its metrics) and "
        "sweep.json, and with --plots sweep_hist.png and sweep_worst.png. Use --compiled "
        "for native code.",
        epilog=SWEEP_EPILOG,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_experiment_arguments(sw)
    src = sw.add_mutually_exclusive_group(required=True)
    src.add_argument("--grid", action="append", metavar="NAME=V1,V2,...", help="grid axis")
    src.add_argument("--cases", type=Path, metavar="FILE.csv", help="CSV of cases")
    src.add_argument(
        "--monte-carlo", type=Path, metavar="FILE.json", help="Monte Carlo spec (JSON)"
    )
    add_monte_carlo_counts(sw)
    sw.add_argument("--out", type=folder, default=Path("out/sweep"), help="output directory")
    sw.add_argument(
        "--backend",
        choices=("auto", "process", "thread", "serial"),
        default="auto",
        help="local parallelism: auto takes thread with --compiled (each case in the C loop, "
        "GIL released), process otherwise (docs/performance.md)",
    )
    sw.add_argument("--workers", type=int, default=None, help="processes or threads; all cores")
    sw.add_argument("--batch", type=int, default=50, help="cases per batch")
    sw.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="run on this Dask scheduler instead"
    )
    sw.add_argument("--resume", action="store_true", help="continue out/sweep.csv")
    sw.add_argument(
        "--plots", action="store_true", help="also write sweep_hist.png and sweep_worst.png"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")

    b = sub.add_parser(
        "bench",
        help="the benchmark suite: per-sample loop vs VM vs compiled, batches, scaling, memory",
        description="Times the paper's 10 s scenario three ways, Monte Carlo throughput, "
        "scaling in horizon, links and batch size, peak memory, and one step of the "
        "compiled RealtimeController against a CasADi call, all in one run; prints "
        "medians and ratios and writes bench.json and log-log plots (docs/performance.md).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    b.add_argument("--out", type=folder, default=Path("out/bench"), help="output directory")
    b.add_argument("--repeats", type=int, default=5, help="timed repeats (medians)")
    b.add_argument(
        "--quick", action="store_true", help="small sizes, for a smoke test (not the targets)"
    )
    b.add_argument("--cache-dir", default=None, help="cache of compiled code")


def add_monte_carlo_counts(p: argparse.ArgumentParser) -> None:
    """``--runs`` and ``--mc-seed`` beside ``--monte-carlo`` (sweep, tune)."""
    p.add_argument("--runs", type=int, default=None, help="Monte Carlo runs (overrides spec)")
    p.add_argument("--mc-seed", type=int, default=None, help="Monte Carlo seed (overrides spec)")


def monte_carlo_of(args: argparse.Namespace, res: Resolved) -> list[Case] | None:
    """The cases of ``--monte-carlo`` around the resolved experiment, with ``--runs`` and
    ``--mc-seed``; None without it (then neither count may be given)."""
    from symtdc.sweep.apply import nominal_values
    from symtdc.sweep.spec import load_monte_carlo, monte_carlo_cases

    if not args.monte_carlo:
        if args.runs is not None or args.mc_seed is not None:
            raise SymtdcInputError("--runs and --mc-seed apply to --monte-carlo only")
        return None
    return monte_carlo_cases(
        load_monte_carlo(args.monte_carlo), nominal_values(res.params, res.gains),
        res.gains.layout().names, res.params.n, args.runs, args.mc_seed, params_obj=res.params,
    )  # fmt: skip


def run_sweep_command(args: argparse.Namespace) -> int:
    """``symtdc sweep``."""
    from symtdc.sweep import SweepInterrupted, run_sweep
    from symtdc.sweep.spec import csv_cases, grid_cases, parse_grid

    exp = experiment_and_file(args)[0]
    res = exp.resolve()
    n, names = res.params.n, res.gains.layout().names
    cases = monte_carlo_of(args, res)
    if cases is None and args.grid:
        cases = grid_cases(parse_grid(args.grid), names, n, res.params)
    elif cases is None:
        cases = csv_cases(args.cases, names, n, res.params)
    backend = "dask" if args.scheduler else args.backend
    try:
        out = run_sweep(
            exp,
            cases,
            args.out,
            backend=backend,
            workers=args.workers,
            batch=args.batch,
            scheduler=args.scheduler,
            resume=args.resume,
            cache=args.cache_dir,
            progress=not args.quiet,
            plots=args.plots,
        )
    except SweepInterrupted as exc:
        if sys.stderr.isatty():
            print(file=sys.stderr)  # end the progress bar's line
        print(str(exc), file=sys.stderr)
        return EXIT_INTERRUPTED
    print(
        f"{out.ran} cases run ({out.skipped} already done), {out.diverged} diverged, "
        f"{out.invalid} invalid, in {out.seconds:.1f} s on '{out.backend}'"
    )
    for f in out.files:
        print(f"wrote {f}")
    return 0


def run_bench_command(args: argparse.Namespace) -> int:
    """``symtdc bench``."""
    from symtdc import _validate as v
    from symtdc.benchmark import run_suite

    v.positive_int("--repeats", args.repeats)
    from symtdc.realtime.bench import realtime_bench

    report = run_suite(
        args.out,
        repeats=args.repeats,
        quick=args.quick,
        cache=args.cache_dir,
        log=print,
        items={"realtime": realtime_bench},
    )
    print(f"wrote {report}", file=sys.stderr)
    return 0
