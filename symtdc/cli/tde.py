"""``symtdc tde check``: Lemma 2's TDE condition as a command.

Hooked into ``symtdc`` by :func:`add_parser` and :func:`run`. Exit codes: 0 the condition
holds, 3 it fails somewhere, 2 bad input.
"""

from __future__ import annotations

import argparse
from typing import Any

from symtdc._validate import check_tde
from symtdc.cli.args import add_json_report, add_options, add_sets, file_scenario
from symtdc.cli.declared import build
from symtdc.cli.main import EXIT_OK, EXIT_VIOLATION
from symtdc.cli.report import check_json, emit
from symtdc.controllers import CONTROLLER_NAMES
from symtdc.defaults import LINKS
from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.lemma2 import Region, check_lemma2
from symtdc.models import MODEL_NAMES, build_model
from symtdc.options import parse_sets

#: the experiment's keys that tde check's options set (its --step and --seed sample the
#: check, not the run); a gains file's loop fills the rest
FILE_KEYS: frozenset[str] = frozenset(
    {"controller", "model", "robot", "links", "reference", "time", "sets"}
)
EPILOG = "Exit codes: 0 the condition holds, 3 it fails somewhere, 2 bad input."


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``tde`` and its ``check`` subcommand to the ``symtdc`` subparsers ``sub``."""
    tde = sub.add_parser(
        "tde",
        help="Lemma 2 of the time-delay estimate: ||I - M(q)^-1 Mbar||_2 < 1",
        description="Lemma 2's TDE condition over the reference trajectory and a joint box.",
        epilog=EPILOG,
    )
    ts = tde.add_subparsers(dest="tde_command", required=True, metavar="SUBCOMMAND")
    chk = ts.add_parser(
        "check",
        help="worst ||I - M(q)^-1 Mbar||_2, where it occurs, passing scales, the best Mbar",
        description="Evaluate ||I - M(q)^-1 Mbar||_2 over q_d(t), t in [0, TIME], and over a "
        "joint box (default: the box the trajectory spans), refine the worst point, give the "
        "factors s for which s*Mbar passes and the diagonal Mbar that minimises the worst "
        "norm (cvxpy + Clarabel). Mbar is the controller's preset unless --set Mbar=...",
        epilog=EPILOG,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    chk.add_argument(
        "--model",
        default="printed",
        help=f"robot model: {', '.join(MODEL_NAMES)} or urdf:PATH (docs/robots.md)",
    )
    chk.add_argument(
        "--robot",
        default=None,
        help="a robot of example-robot-data with its scenario (reference, Mbar), instead "
        "of --model (pip install 'symtdc[robots]')",
    )
    chk.add_argument("--links", type=int, default=LINKS, help="number of joints (lagrange)")
    chk.add_argument(
        "--gains",
        default=None,
        metavar="FILE",
        help="Mbar from a gains file (symtdc-gains/2 or /1), and the loop it records (model, "
        "controller, reference, horizon, arm parameters) for the options not given",
    )
    chk.add_argument(
        "--controller",
        choices=CONTROLLER_NAMES,
        default="tdc",
        help="take Mbar from this controller's preset gains (a robot's: its scenario's)",
    )
    add_sets(
        chk,
        "Mbar (one value per joint) or an arm parameter of the model, "
        "e.g. --set Mbar=1,0.9; repeatable",
    )
    chk.add_argument(
        "--reference",
        default=None,
        help="q_d(t), as for simulate (default: sin(2*pi*t), or a robot's scenario)",
    )
    add_options(chk, Region)
    chk.add_argument(
        "--no-optimise", action="store_true", help="skip the search for the best diagonal Mbar"
    )
    add_json_report(chk)
    return tde


def resolve_check(args: argparse.Namespace) -> tuple[Any, Any, tuple[float, ...], Any, Any]:
    """Model, parameters, M̄, reference and region from the options (validated).

    The model, its parameters, the gains and the reference are resolved as ``simulate``
    resolves them (:class:`symtdc.experiment.Experiment`), so every model source works:
    the planar arms, ``urdf:PATH`` and ``--robot`` with its scenario.
    """
    if args.robot is None and args.model in ("printed", "lagrange") and args.links >= 1:
        check_tde(args.time, args.step, args.samples, args.links)  # before the model
    sets = parse_sets(args.sets or [])
    exp_kw: dict[str, Any] = {"controller": args.controller, "model": args.model,
                              "links": args.links, "robot": args.robot, "sets": sets,
                              "time": args.time, "gains": args.gains,
                              "reference": args.reference}  # fmt: skip
    exp = file_scenario(Experiment.from_fields(**exp_kw), args, check=True, only=FILE_KEYS)[0]
    probe = Experiment.from_fields(**{**exp.as_dict(), "sets": {}}).resolve()
    names = probe.gains.layout().names
    if "Mbar" not in names:
        raise ParameterError(f"--controller {exp.controller}: has no Mbar (no TDE)")
    others = sorted(k for k in sets if k in names and k != "Mbar")
    if others:
        raise ParameterError(f"--set: tde check uses Mbar only among the gains, got {others}")
    res = exp.resolve()
    n = res.params.n
    if args.q_max is not None and len(args.q_max) not in (1, n):
        raise ParameterError(f"--q-max: expected 1 or {n} values, got {len(args.q_max)}")
    q_max = None if args.q_max is None else args.q_max * (n if len(args.q_max) == 1 else 1)
    region = build(Region, args, time=res.settings.time, q_max=q_max)
    check_tde(args.time, args.step, args.samples, n)
    check_json(args.json)
    model = res.model if res.model is not None else build_model(res.model_spec, n)
    return model, res.params, res.gains.values()["Mbar"], res.reference, region


def run(args: argparse.Namespace) -> int:
    """Run ``symtdc tde check``; returns the exit code."""
    model, params, mbar, reference, region = resolve_check(args)
    report = check_lemma2(model, params, mbar, reference, region, optimise=not args.no_optimise)
    emit(args.json, report.as_dict(), report.format())
    return EXIT_OK if report.holds else EXIT_VIOLATION
