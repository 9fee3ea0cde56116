"""``symtdc tune``: certified gain tuning; and the certificates the tuner is handed.

The core tuner (:mod:`symtdc.tuning`) never imports :mod:`symtdc.lmi`; this module hands
it the Lemma 1 constraint (:func:`symtdc.lmi.run_check.lemma1_constraint`) and re-checks
the result with the release gate of ``symtdc codegen``
(:func:`symtdc.codegen.gate.release_gate`: the host closed loop, Lemma 1's five
conditions, Lemma 2). The loop tuned is the loop that ships: without
``--measurement`` it is the controller's export sensing (the ``measurement`` column of
the controller table, :class:`symtdc.controllers.ControllerSpec`), as ``codegen``
exports it. Exit codes: 0 tuned gains that pass every constraint and the gate, 3 no
feasible candidate within the budget or tuned gains that fail the gate, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from symtdc._outputs import check_output_dir, write_atomic
from symtdc.cli.args import add_experiment_arguments, experiment_and_file
from symtdc.cli.batch import add_monte_carlo_counts, monte_carlo_of
from symtdc.cli.declared import default, export_sensing_option
from symtdc.cli.main import EXIT_INTERRUPTED, EXIT_OK, EXIT_VIOLATION
from symtdc.codegen.gate import final_check
from symtdc.controllers import controller_spec
from symtdc.controllers.table import TUNABLE
from symtdc.options import parse_sets
from symtdc.sweep.local import Interrupts
from symtdc.tuning import BACKENDS, Objective, TuneSpec, parse_free, parse_weights, tune
from symtdc.tuning.output import write_gains

log = logging.getLogger(__name__)
EPILOG = (
    "Free gains: --free NAME=LO:HI (repeatable), by symbol (beta, KS, Mbar, T, L1, k1, ...; "
    "KS_2 for joint 2 alone); LO > 0 searches on log10. Objective terms: e_rms, e_max (after "
    "--settle), chatter, tau_peak. Constraints (infeasible, not penalised): Lemma 1 for the "
    "observer's gains, Lemma 2 for Mbar, no divergence, --tau-limit. Final check: codegen's "
    "release gate on the tuned gains. Exit codes: 0 tuned, 3 no feasible candidate found or "
    "the tuned gains fail the release gate, 2 bad input, 130 interrupted (Ctrl-C or SIGTERM; "
    "the history is kept for --resume). See docs/tuning.md."
)


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``tune`` on the top-level subparsers."""
    p = sub.add_parser(
        "tune",
        help="certified gain tuning: differential evolution under Lemma 1, Lemma 2, no divergence",
        description="Minimise an objective over the gains named in --free, on the nominal run "
        "plus an optional Monte Carlo spec, with scipy's differential evolution (vectorized, "
        "deferred updating): each generation is one batch through the sweep machinery, on "
        "local processes or Dask. Writes gains.json, history.csv, convergence.png, "
        "tune.json and final_check.json into --out; --resume continues from it.",
        epilog=EPILOG,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_experiment_arguments(p)
    export_sensing_option(p)
    p.add_argument("--free", action="append", default=None, metavar="NAME=LO:HI",
                   help="a gain to tune and its bounds; repeatable (default for "
                   f"{', '.join(TUNABLE)}: the search space of docs/tuning.md)")  # fmt: skip
    p.add_argument("--start", action="append", default=None, metavar="NAME=VALUES",
                   help="start member's value of a gain (default the experiment's)")  # fmt: skip
    weights = ",".join(f"{k}={w:g}" for k, w in default(Objective, "weights").items())
    p.add_argument("--objective", default=weights, help="weights, e.g. e_rms=1,chatter=1e-4")
    p.add_argument("--settle", type=float, default=None,
                   help=f"e_max counts after this time (s); default "
                   f"{default(Objective, 'settle'):g} s")  # fmt: skip
    p.add_argument("--tau-limit", type=float, default=None, help="peak |tau| limit (N m)")
    p.add_argument("--monte-carlo", type=Path, default=None, metavar="FILE.json",
                   help="scenarios beside the nominal run, a sweep Monte Carlo spec")  # fmt: skip
    add_monte_carlo_counts(p)
    p.add_argument("--generations", type=int, default=default(TuneSpec, "generations"),
                   help="generations (maxiter)")  # fmt: skip
    p.add_argument("--popsize", type=int, default=default(TuneSpec, "popsize"),
                   help="population = POPSIZE x free gains")  # fmt: skip
    p.add_argument("--search-seed", type=int, default=default(TuneSpec, "seed"),
                   help="seed of the search")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("out/tune"), help="output directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--backend", choices=BACKENDS, default="process", help="where batches run")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (backend dask)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def export_sensing_args(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` with ``measurement`` set to the controller's export sensing when the
    command line gave none (the ``measurement`` column of the controller table, the
    default of ``symtdc codegen`` too)."""
    if getattr(args, "measurement", None) is None:
        args.measurement = controller_spec(args.controller).measurement
    return args


def run(args: argparse.Namespace) -> int:
    """``symtdc tune``."""
    from symtdc.lmi.run_check import lemma1_constraint

    exp = experiment_and_file(export_sensing_args(args))[0]
    res = exp.resolve()
    scenarios: list[dict[str, Any]] = [{}]
    scenarios += [dict(c.changes) for c in monte_carlo_of(args, res) or []]

    free_texts, start, space = args.free, {}, controller_spec(exp.controller).tuning
    if not free_texts and space is not None:
        free_texts, start = space.free, dict(space.start)
    start.update({k: (v[0] if len(v) == 1 else v) for k, v in parse_sets(args.start or []).items()})
    settle = default(Objective, "settle") if args.settle is None else args.settle
    spec = TuneSpec(
        exp,
        tuple(parse_free(free_texts or [], res.gains.layout().names)),
        Objective(parse_weights(args.objective), settle, args.tau_limit),
        tuple(scenarios),
        args.generations,
        args.popsize,
        args.search_seed,
        start or None,
    )
    spec.check(res, args.workers, settle_given=args.settle is not None)
    check_output_dir("--out", args.out)  # before the search: its files must land
    backend = "dask" if args.scheduler else args.backend
    checks: dict[str, Any] = {}

    def write_checks(result: Any) -> list[Path]:  # inside tune's folder lock
        from symtdc.certificates import from_gate

        checks.update(final_check(exp, res, result.gains, args.cache_dir))
        path = result.out / "final_check.json"
        write_atomic(path, json.dumps(checks, indent=2, default=str) + "\n")
        # gains.json again, with the gate's certificates (Lemma 1, Lemma 2, the closed loop)
        write_gains(result.out / "gains.json", spec.base.controller, result.gains, result.best,
                    spec, from_gate(checks.get("gate", {})))  # fmt: skip
        return [path]

    try:
        with Interrupts():  # SIGTERM as Ctrl-C: stop the workers, keep the history
            result = tune(
                spec, args.out, lemma1=lemma1_constraint(res), backend=backend,
                workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                finish=write_checks,
            )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"symtdc: tune interrupted; {args.out / 'history.csv'} keeps every finished "
            "generation: rerun with --resume to continue",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    _report(result, checks)
    certified = checks.get("gate", {}).get("passed", False)
    if result.feasible and not certified:
        for msg in checks.get("gate", {}).get("failures", []):
            print(f"symtdc: tuned gains fail the release gate: {msg}", file=sys.stderr)
    return EXIT_OK if result.feasible and certified else EXIT_VIOLATION


def compare_to_start(improvement: float) -> str:
    """Start objective / tuned objective in words: "2.50x better", "1.04x worse" (the
    start gains may lie outside the --free bounds, where the search does not go), or
    "as good"."""
    import math

    if not math.isfinite(improvement):
        return "better (tuned objective 0)" if improvement > 0 else "not comparable"
    if improvement > 1:
        return f"{improvement:.3g}x better"
    if improvement < 1:
        return f"{1 / improvement:.3g}x worse; the start gains stay the better choice"
    return "as good"


def _report(result: Any, checks: dict[str, Any]) -> None:
    b, s = result.best, result.start
    gens = max(result.generations - 1, 0)  # populations evaluated, less the initial one
    print(f"tuned in {result.seconds:.1f} s: initial population and {gens} generation"
          f"{'' if gens == 1 else 's'}, {result.evaluations} candidates, "
          f"{result.simulated} runs")  # fmt: skip
    if b.feasible:
        start = f"{s.objective:.6g}{'' if s.feasible else ', infeasible'}"
        print(f"objective {b.objective:.6g} (start gains {start}: "
              f"{compare_to_start(result.improvement)})")  # fmt: skip
    else:
        print(f"no feasible candidate: {b.note}")
    for k, v in result.gains.values().items():
        print(f"  {k:<6} {v}")
    if "gate" in checks:
        print("final check, " + "\n".join(checks["gate"]["lines"]))
    for f in result.files:
        print(f"wrote {f}")
