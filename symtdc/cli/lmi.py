"""``symtdc lmi check | lipschitz | design``: the command-line side of the LMI tools.

Hooked into ``symtdc`` by :func:`add_parser` and :func:`run`. Exit codes: 0 all conditions
hold (or the design passes its check), 3 a condition fails (or no gains meet the design),
2 bad input, 1 solver failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from symtdc import _validate as v
from symtdc._outputs import check_output_path
from symtdc.cli.args import GIVEN, add_json_report, add_options, add_sets, check_usable, floats
from symtdc.cli.declared import build, default
from symtdc.cli.main import EXIT_FAILED, EXIT_OK, EXIT_VIOLATION
from symtdc.cli.report import check_json, emit
from symtdc.controllers import CONTROLLER_NAMES, F_VARIANTS, gains_class
from symtdc.defaults import LINKS, REFERENCE, TIME, H
from symtdc.errors import DimensionError, ParameterError
from symtdc.gains_io import GainsFile, open_gains, preset_gains, write_gains
from symtdc.lmi._data import check_lipschitz
from symtdc.lmi.check import check_lemma1
from symtdc.lmi.design import DesignSpec, design_gains
from symtdc.lmi.errors import SolverError
from symtdc.lmi.lipschitz import lipschitz_bound
from symtdc.lmi.sampling import Sampling
from symtdc.lmi.solvers import DEFAULT_SOLVER, check_solver
from symtdc.models import MODEL_NAMES, ROBOT_PREFIX, check_spec, load_model, model_scenario
from symtdc.models.urdf.robots import ROBOT_NAMES
from symtdc.options import apply_overrides, parse_sets

EPILOG = "Exit codes: 0 all conditions hold, 3 a condition fails, 2 bad input, 1 solver failure."


def _gains_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--links", type=int, default=None,
        help=f"number of joints n (default {LINKS}, or the file's)",
    )
    p.add_argument(
        "--robot",
        choices=ROBOT_NAMES,
        default=None,
        help="a robot of example-robot-data: n, the observer gains and M̄ of its default "
        "scenario, and the box of its reference (docs/robots.md)",
    )
    p.add_argument(
        "--preset",
        choices=("default", "paper"),
        default="default",
        help="observer gains to start from: 'paper' (section 5, n = 2) or 'default' "
        "(the paper's for n = 2, joint 1's values on every joint otherwise)",
    )
    p.add_argument(
        "--gains",
        "--observer-gains",
        dest="gains_file",
        type=Path,
        default=None,
        metavar="FILE",
        help="start from the observer gains of a gains file (symtdc-gains/2 or /1, from "
        "--save-gains or tune), or of an older 'symtdc lmi design --json' report; --set "
        "applies after it; lmi check takes the file's h, observer substeps and F, reference "
        "and horizon for the options not given (--observer-gains is the older name)",
    )
    add_sets(
        p,
        "override an observer gain (T, L1, L2, chi: one value per joint; k1, k2, k3, "
        "gamma: one value), e.g. --set L1=5,5; repeatable",
    )


def _box_args(p: argparse.ArgumentParser, with_f: bool) -> None:
    if with_f:
        src = p.add_mutually_exclusive_group()
        src.add_argument(
            "--lipschitz",
            type=float,
            default=None,
            metavar="CBAR",
            help="the Lipschitz bound Cbar >= 0 to use",
        )
        src.add_argument(
            "--F",
            dest="F",
            choices=F_VARIANTS,
            default=None,
            help="estimate Cbar for this F variant of the observer (default: paper, Cbar = 0)",
        )
    p.add_argument(
        "--model",
        type=_model_name,
        default=None,
        help="model inside F = model (default: printed for n = 2, lagrange otherwise), "
        "or 'urdf:PATH': a URDF arm with its default scenario, like --robot (F = paper "
        "or tde only)",
    )
    p.add_argument(
        "--q-max",
        type=floats,
        default=None,
        help="box: |q_i| <= Q_MAX (rad); default 1.2 max |q_d| over --reference",
    )
    p.add_argument(
        "--dq-max",
        type=floats,
        default=None,
        help="box: |dq_i|, |dq_hat_i| <= DQ_MAX (rad/s); default 1.6 max |dq_d| over --reference",
    )
    p.add_argument(
        "--reference",
        default=REFERENCE,
        help="q_d(t) of the run, as 'symtdc simulate --reference' takes it: the default box",
    )
    p.add_argument(
        "--time", type=float, default=TIME, help="horizon over which --reference is sampled (s)"
    )
    for flag, kw, text in (("--samples", "samples", "random points sampled in the box"),
                           ("--seed", "seed", "sampling seed"),
                           ("--max-boxes", "max_boxes", "budget of the guaranteed bound (boxes)")):
        p.add_argument(flag, type=int, default=default(lipschitz_bound, kw), help=text)  # fmt: skip


def _solver_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--solver", default=DEFAULT_SOLVER, help="SDP solver known to cvxpy")


def _sampling_args(p: argparse.ArgumentParser, design: bool) -> None:
    add_options(p, Sampling)
    if design:
        p.set_defaults(substeps=None)
    p.add_argument(
        "--continuous-only",
        action="store_true",
        help="the paper's four conditions only, without the sampled-data condition 5",
    )


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``lmi`` and its subcommands to the ``symtdc`` subparsers ``sub``."""
    fmt = argparse.ArgumentDefaultsHelpFormatter
    lmi = sub.add_parser(
        "lmi",
        help="Lemma 1 of the observer: check, Lipschitz bound, gain design",
        description="Lemma 1 (eq. (23)) of the observer (18) as convex programs (cvxpy).",
        epilog=EPILOG,
    )
    ls = lmi.add_subparsers(dest="lmi_command", required=True, metavar="SUBCOMMAND")
    chk = ls.add_parser(
        "check",
        help="decide the four conditions of Lemma 1 and the sampled-data condition",
        description="Decide every condition of eq. (23) on one certificate (P, sigma) that "
        "minimises R of eq. (29), re-verified in numpy, and condition 5: the observer as it "
        "runs (explicit Euler at --h with --substeps) has a discrete Lyapunov certificate. "
        "Cbar from --lipschitz, or estimated for --F (paper and tde do not depend on x2: "
        "Cbar = 0).",
        epilog=EPILOG,
        formatter_class=fmt,
    )
    _gains_args(chk)
    _box_args(chk, with_f=True)
    _solver_arg(chk)
    _sampling_args(chk, design=False)
    chk.add_argument(
        "--form", choices=("joint", "full"), default="joint", help="n small LMIs or one big one"
    )
    add_json_report(chk)

    lip = ls.add_parser(
        "lipschitz",
        help="estimate the Lipschitz bound Cbar of an F variant over a box",
        description="Cbar = sup ||dF/dx2||_2 over a box of (q, dq_hat): a dense sampled "
        "supremum and a guaranteed upper bound by interval arithmetic with branch and bound.",
        epilog="Exit codes: 0 ok, 2 bad input.",
        formatter_class=fmt,
    )
    lip.add_argument("--F", dest="F", choices=F_VARIANTS, default="model")
    lip.add_argument("--links", type=int, default=LINKS, help="number of joints n")
    _box_args(lip, with_f=False)
    lip.add_argument(
        "--no-guaranteed", action="store_true", help="skip the interval-arithmetic bound"
    )
    lip.add_argument(
        "--friction", choices=("sign", "tanh"), default=default(lipschitz_bound, "friction"),
        help="friction inside F",
    )
    add_json_report(lip)

    des = ls.add_parser(
        "design",
        help="design L1, L2 and k1 (or chi) that satisfy Lemma 1 with margins",
        description="For T (or each T of a grid, or a search of T), L1 and L2 by Y = P L "
        "under conditions 1-4 and the sampled-data condition 5 on the same P (if there is "
        "no such P: conditions 1-4 with l1 <= t + 1.5/dt, condition 5 left to the check), "
        "then the smallest k1 with k1 - R(k1) >= eta_min (or the largest chi for the given "
        "k1), then a check of all five. "
        'Prints --set arguments; --json FILE holds them under "gains" for '
        "'symtdc simulate --observer-gains FILE'.",
        epilog="Exit codes: 0 designed gains pass the check, 3 no gains meet the requirements, "
        "2 bad input, 1 solver failure.",
        formatter_class=fmt,
    )
    _gains_args(des)
    _box_args(des, with_f=True)
    _solver_arg(des)
    _sampling_args(des, design=True)
    des.add_argument(
        "--T",
        type=floats,
        default=None,
        help="diagonal of T to design for; default: search T = t I from t_min = Cbar + "
        "k2 sqrt(n) upward (unless --T-grid, --set T= or --observer-gains gives T)",
    )
    des.add_argument(
        "--T-grid", type=floats, default=None, metavar="S1,S2,...", help="search T = s T"
    )
    add_options(des, DesignSpec)
    des.add_argument("--json", type=Path, default=None, metavar="FILE", help="write JSON here")
    des.add_argument(
        "--controller",
        choices=CONTROLLER_NAMES,
        default=None,
        help="controller of --save-gains: its law's gains come from --gains, or its preset "
        "(default: the --gains file's controller, else velocity-free)",
    )
    des.add_argument(
        "--save-gains",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the designed observer gains, with the controller's law gains it started "
        "from, as a gains file for --gains of simulate, sweep, lmi check and codegen",
    )
    return lmi


def _model_name(text: str) -> str:
    if text in MODEL_NAMES or text.startswith("urdf:"):
        return text
    raise argparse.ArgumentTypeError(
        f"unknown model {text!r}; expected one of {list(MODEL_NAMES)} or urdf:PATH"
    )


def _plant_scenario(args: argparse.Namespace) -> Any:
    """The URDF arm's default scenario for --robot or --model urdf:PATH (None without);
    its reference and horizon become the box's (docs/lmi.md §8)."""
    robot = getattr(args, "robot", None)
    model = getattr(args, "model", None)
    urdf = model is not None and model.startswith("urdf:")
    if robot is None and not urdf:
        return None
    if robot is not None and urdf:
        raise ParameterError(f"--robot {robot} and --model {model}: give one of them")
    if getattr(args, "F", None) == "model":
        raise ParameterError(
            "--F model is built on the planar arms; a URDF arm's observer runs F = paper "
            "or tde (Cbar = 0)"
        )
    spec = check_spec(ROBOT_PREFIX + robot if robot is not None else model)
    plant = load_model(spec, None)
    scen = model_scenario(spec, plant)
    if args.reference == REFERENCE:
        args.reference, args.time = scen.reference, scen.time
        args.reference_from_arm = True
    args.arm_flag = f"--robot {robot}" if robot is not None else f"--model {model}"
    args.model = None  # F = paper / tde: no model inside F
    return scen


def run(args: argparse.Namespace) -> int:
    """Run ``symtdc lmi ...``; returns the exit code."""
    try:
        if args.lmi_command == "check":
            return _check(args)
        if args.lmi_command == "lipschitz":
            return _lipschitz(args)
        return _design(args)
    except SolverError as exc:
        print(f"symtdc: solver failure: {exc}", file=sys.stderr)
        return EXIT_FAILED


def _start(args: argparse.Namespace) -> tuple[Any, Any, str, Any]:
    """Observer gains (file or preset, then --set), the controller's whole gains with
    them, the controller's name, and the gains file read (or None)."""
    n = None if args.links is None else v.positive_int("--links", args.links)
    path = args.gains_file
    scen = _plant_scenario(args)
    got = None if path is None else open_gains(path)
    gf = got if isinstance(got, GainsFile) else None
    controller = getattr(args, "controller", None) or (gf.controller if gf else "velocity-free")
    preset = gains_class(controller, "observer").default
    if scen is not None and path is None:
        n_arm = len(scen.q0)
        if n is not None and n != n_arm:
            raise DimensionError(f"--links {n}: the arm has {n_arm} joints")
        full = preset(n_arm)
        full = full.replace(**scen.gains_for(full.layout().names))
        # check: the scenario's observer gains; design: from the preset, as the scenario's
        # own gains were designed (docs/robots.md), with the scenario's law gains
        obs = full.observer if args.lmi_command == "check" else None
        obs = preset_gains(args.preset, n_arm) if obs is None else obs
    elif gf is not None:
        full = gf.apply(preset(gf.joints), controller)
        obs = full.observer
    else:
        obs = got if got is not None else preset_gains(args.preset, LINKS if n is None else n)
        full = preset(obs.n)
    if n is not None and obs.n != n:
        raise DimensionError(f"--gains: {path} has gains for {obs.n} joints, --links is {n}")
    obs = apply_overrides(parse_sets(args.sets or []), gains=obs).gains
    return obs, full.replace(**obs.values()), controller, gf


def _lipschitz_report(args: argparse.Namespace, F: str, n: int) -> Any:
    model = args.model or ("printed" if n == 2 else "lagrange")
    q_max, dq_max = args.q_max, args.dq_max
    if q_max is None or dq_max is None:
        from symtdc.lmi.box import reference_box

        rq, rdq = reference_box(args.reference, n, time=args.time, h=getattr(args, "h", H))
        q_max = rq if q_max is None else q_max
        dq_max = rdq if dq_max is None else dq_max
    return lipschitz_bound(
        F, n, model=model, q_max=q_max, dq_max=dq_max, samples=args.samples,
        seed=args.seed, max_boxes=args.max_boxes,
        friction=getattr(args, "friction", "sign"),
        guaranteed=not getattr(args, "no_guaranteed", False),
    )  # fmt: skip


def _cbar(args: argparse.Namespace, n: int) -> tuple[float, Any, str]:
    if args.lipschitz is not None:
        C = check_lipschitz(args.lipschitz)
        return C, None, f"Cbar = {C:.6g} (given by --lipschitz)"
    F = args.F or "paper"
    rep = _lipschitz_report(args, F, n)
    why = rep.reason or f"{rep.used_kind} bound over the box {_box_text(args, rep)}"
    return rep.used, rep, f"Cbar = {rep.used:.6g} for F = {F} ({why})"


def _with_cbar(data: dict[str, Any], how: str, lip: Any) -> dict[str, Any]:
    """A report's JSON with where C̄ came from and, when estimated, its report."""
    data["lipschitz_source"] = how
    if lip is not None:
        data["lipschitz_report"] = lip.as_dict()
    return data


def _box_text(args: argparse.Namespace, rep: Any) -> str:
    """The box of ``rep`` and where it comes from."""

    def f(x: tuple[float, ...]) -> str:
        return ",".join(f"{a:.4g}" for a in x) if len(set(x)) > 1 else f"{x[0]:.4g}"

    box = f"|q_i| <= {f(rep.q_max)} rad, |dq_i| <= {f(rep.dq_max)} rad/s"
    derived = [n for n, a in (("q", args.q_max), ("dq", args.dq_max)) if a is None]
    if not derived:
        return box
    from symtdc.lmi.box import DQ_MARGIN, Q_MARGIN

    return (f"{box}; {' and '.join(derived)} from --reference '{args.reference}' over "
            f"{args.time:g} s: {Q_MARGIN:g} max |q_d|, {DQ_MARGIN:g} max |dq_d|")  # fmt: skip


#: lmi check's options that a gains file's scenario fills: dest -> scenario key
FILE_OPTIONS: dict[str, str] = {
    "h": "h",
    "substeps": "observer_substeps",
    "F": "observer_f",
    "reference": "reference",
    "time": "time",
    "model": "model",
    "robot": "robot",
}


def _file_scenario(args: argparse.Namespace, gf: Any) -> None:
    """The gains file's loop as the defaults of :data:`FILE_OPTIONS` not given, and one
    line on stderr naming those given with another value."""
    from symtdc.scenario import notice_line

    check_usable(gf, args, check=True)
    if gf is None or gf.scenario is None:
        return
    given = getattr(args, GIVEN, frozenset())
    scen, changed = gf.scenario, []
    for dest, key in FILE_OPTIONS.items():
        if key not in scen or not hasattr(args, dest):
            continue
        value = scen[key]
        if dest == "F" and getattr(args, "lipschitz", None) is not None:
            continue  # C-bar given: F does not enter
        if dest == "model" and (value not in MODEL_NAMES or scen.get("robot")):
            continue  # a URDF loop: lmi check's model is the planar one inside F
        if dest == "robot" and value is None:
            continue
        if dest not in given:
            setattr(args, dest, value)
        elif getattr(args, dest) != value:
            changed.append((key, value, getattr(args, dest)))
    line = notice_line(gf, changed)
    if line is not None:
        print(f"symtdc: note: {line}", file=sys.stderr)


def _check(args: argparse.Namespace) -> int:
    g, _, _, gf = _start(args)
    _file_scenario(args, gf)
    solver = check_solver(args.solver)
    check_json(args.json)
    sampling = None if args.continuous_only else build(Sampling, args)  # --h, --substeps
    C, lip, how = _cbar(args, g.n)
    report = check_lemma1(g, C, solver=solver, form=args.form, sampling=sampling)
    emit(args.json, _with_cbar(report.as_dict(), how, lip), f"{how}\n{report.format()}")
    return EXIT_OK if report.holds else EXIT_VIOLATION


def _lipschitz(args: argparse.Namespace) -> int:
    n = v.positive_int("--links", args.links)
    if args.model is not None and args.model.startswith("urdf:"):
        raise ParameterError(
            f"--model {args.model}: F = model is built on the planar arms; a URDF arm's "
            "observer runs F = paper or tde, whose Cbar is 0"
        )
    check_json(args.json)
    rep = _lipschitz_report(args, args.F, n)
    emit(args.json, rep.as_dict(), rep.format())
    return EXIT_OK


def _design(args: argparse.Namespace) -> int:
    g, start, controller, gf = _start(args)
    solver = check_solver(args.solver)
    for label, path in (("--json", args.json), ("--save-gains", args.save_gains)):
        if path is not None:
            check_output_path(label, path)
    C, lip, how = _cbar(args, g.n)
    h = None if args.continuous_only else args.h
    spec = build(DesignSpec, args, lipschitz=C, h=h, substeps=args.substeps)
    t_given = args.gains_file is not None or "T" in parse_sets(args.sets or [])  # T of --gains
    search = args.T is None and args.T_grid is None and not t_given  # or of --set T=...
    res = design_gains(g, spec, T=args.T, T_grid=args.T_grid, search_T=search, solver=solver)
    emit(args.json, _with_cbar(res.as_dict(), how, lip), f"{how}\n{res.format()}")
    if args.save_gains is not None:
        if res.ok and res.gains is not None:
            _save_design(args, res, start.replace(**res.gains.values()), controller, gf, how)
        else:
            print(f"not writing {args.save_gains}: no designed gains pass the check")
    if res.ok:
        print("next: " + _next_step(args, res, controller))
    return EXIT_OK if res.ok else EXIT_VIOLATION


def _next_step(args: argparse.Namespace, res: Any, controller: str = "velocity-free") -> str:
    """The simulate command that runs the designed observer as it was certified."""
    cmd = [f"symtdc simulate --controller {controller}"]
    if getattr(args, "arm_flag", None):
        cmd.append(args.arm_flag)
    if args.F == "model":
        cmd.append("--observer-f model")
    if res.sampling is not None:
        if res.sampling.substeps > 1:
            cmd.append(f"--observer-substeps {res.sampling.substeps}")
        if res.sampling.h != H:
            cmd.append(f"--step {res.sampling.h:g}")
    if not getattr(args, "reference_from_arm", False):
        if args.reference != REFERENCE:
            cmd.append(f"--reference '{args.reference}'")
        if args.time != TIME:
            cmd.append(f"--time {args.time:g}")
    if args.save_gains is not None:
        cmd.append(f"--gains {args.save_gains}")
    else:
        cmd.append(f"--observer-gains {args.json}" if args.json else " ".join(res.set_args()))
    return " ".join(cmd)


def _design_scenario(args: argparse.Namespace, res: Any, gf: Any) -> dict[str, Any]:
    """The loop the design was made for, by the names of ``simulate`` (symtdc.scenario):
    the observer, its F, h and substeps, the reference and horizon of the box; the rest
    of a ``--gains`` file's loop is kept."""
    scen: dict[str, Any] = dict(gf.scenario or {}) if gf is not None else {}
    scen.update({"velocity": "observer", "reference": args.reference, "time": args.time})
    if args.lipschitz is None:
        scen["observer_f"] = args.F or "paper"
    if res.gains is not None and "links" not in scen:
        scen["links"] = res.gains.n
    if args.model is not None:
        scen["model"] = args.model
    if res.sampling is not None:
        scen["h"] = float(res.sampling.h)
        scen["observer_substeps"] = int(res.sampling.substeps)
    return scen


def _save_design(
    args: argparse.Namespace, res: Any, gains: Any, controller: str, gf: Any, how: str
) -> None:
    from symtdc.certificates import lemma1_record

    provenance: dict[str, Any] = {
        "written_by": "symtdc lmi design",
        "lipschitz": how,
        "eta_min": args.eta_min,
        "lemma1_holds": bool(res.check is not None and res.check.holds),
    }
    if gf is not None:
        provenance["started_from"] = {"file": str(gf.path), "sha256": gf.sha256}
    certificates = {"lemma1": lemma1_record(res.check)} if res.check is not None else {}
    write_gains(
        args.save_gains,
        controller,
        gains,
        provenance,
        scenario=_design_scenario(args, res, gf),
        certificates=certificates,
    )
    print(f"wrote {args.save_gains} (gains file for {controller!r}: --gains {args.save_gains})")
