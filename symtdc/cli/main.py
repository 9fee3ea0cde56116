"""The ``symtdc`` command. Thin: parse, call the library, print.

The library's messages reach the command line through ``logging``: each module logs to
``logging.getLogger(__name__)`` under the ``symtdc`` logger, at INFO for status
("building ...", "writing outputs"), WARNING for what a user should act on, and takes no
``say``/``progress`` callbacks. A single run's own status lines go to the
``symtdc.simulation.run`` logger at DEBUG (sweeps, tuning and the benchmarks run
thousands), which ``symtdc simulate`` shows too. :func:`configure` is the one place that
decides how they look; used as a library, symtdc is silent at INFO unless the caller
configures logging. :func:`as_tool_notes` is the net under the warnings the toolkit does
not prevent where they arise (an overflowing metric is ``inf``, a solver's inaccurate
status goes into the report): any one left, from numpy, cvxpy, matplotlib or ours, is
printed once as ``symtdc: note: <message>``, without Python's source path and line.

Exit codes: :data:`EPILOG`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from symtdc import __version__
from symtdc._outputs import check_distinct, check_output_path, plot_formats
from symtdc.cli.args import (
    GIVEN,
    InfeasibleGainsError,
    add_experiment_arguments,
    add_json_report,
    add_sets,
    experiment_and_file,
    folder,
    given_dests,
)
from symtdc.cli.report import check_json, emit
from symtdc.defaults import LINKS, TIME
from symtdc.errors import DivergenceError, RunInterrupted, SymtdcInputError
from symtdc.experiment import Experiment, Resolved
from symtdc.gains_io import GainsFile
from symtdc.models import MODEL_NAMES
from symtdc.options import apply_overrides, parse_sets
from symtdc.simulation import METRIC_DOCS, SimulationResult
from symtdc.simulation.plant import MUJOCO_INSTALL_HINT as MUJOCO_HINT

log = logging.getLogger(__name__)
EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_VIOLATION = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # the shell's code for a process ended by SIGINT (128 + 2)
EPILOG = (
    "Exit codes: 0 ok, 1 run failed (e.g. diverged; partial outputs are still written), "
    "--require-lmi undecided (a solver failure) or "
    "an output could not be written (a full disk), 2 bad input, 3 check found violations "
    "(--strict, --require-lmi, --require-tde, tde check) or a --gains file marked "
    "infeasible (without --allow-uncertified), 130 interrupted (Ctrl-C)."
)


#: the commands that live in their own module: command -> (module, function(args) -> exit);
#: each module also declares its commands' options (``add_parser``), in this order
COMMANDS: dict[str, tuple[str, str]] = {
    "lmi": ("symtdc.cli.lmi", "run"),
    "codegen": ("symtdc.cli.codegen", "run"),
    "tde": ("symtdc.cli.tde", "run"),
    "sweep": ("symtdc.cli.batch", "run_sweep_command"),
    "bench": ("symtdc.cli.batch", "run_bench_command"),
    "tune": ("symtdc.cli.tune", "run"),
}
#: every command; a first word that is one builds that command's parser only, any other
#: (--help, a typo) the whole parser, so help and errors list every command
ALL_COMMANDS: frozenset[str] = frozenset({"simulate", "paper", "model", "study", *COMMANDS})


def _parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``symtdc`` parser; for a command in ``argv``, with that command only, so a run
    imports nothing the other commands' options need (start-up time: ``simulate`` loads
    no cvxpy, ``tde check`` no matplotlib)."""
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    only = words[0] if words and words[0] in ALL_COMMANDS else None
    top = argparse.ArgumentParser(
        prog="symtdc",
        description="Time-delay control of robot manipulators: symbolic models, "
        "closed-loop simulation through CasADi integrators.",
        epilog=EPILOG,
    )
    top.add_argument("--version", action="version", version=f"symtdc {__version__}")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    if only in (None, "simulate"):
        sim = sub.add_parser(
            "simulate",
            help="run a controller in closed loop and write metrics, CSV, JSON and a plot",
            description="Sampled-data closed loop (ZOH on the torque) over the whole horizon as "
            "one CasADi call. Defaults reproduce the paper's conventional TDC, eq. (6), on "
            "eq. (48) as printed: 10 s, h = 1 ms, q_d = sin(2 pi t), q(0) = q_d(0), dq(0) = 0.",
            epilog=EPILOG,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        add_experiment_arguments(sim)
        _switches(sim, {
            "--require-lmi": "check Lemma 1 for the observer's gains first (lmi check) and "
            "refuse to run, exit 3, when a condition fails",
            "--require-tde": "check Lemma 2 for Mbar over the reference trajectory first (tde "
            "check) and refuse to run, exit 3, when it fails",
        })  # fmt: skip
        sim.add_argument(
            "--save-gains",
            type=Path,
            metavar="FILE",
            help="write the run's gains (after --gains and --set) as a gains file "
            "(symtdc-gains/2) with this run's loop and its certificates (the run, and "
            "--require-lmi/--require-tde) for --gains of simulate, sweep, tune, lmi, tde "
            "and codegen; written after the run, also when it diverged",
        )
        sim.add_argument("--csv", type=Path, help="write the trajectory as CSV")
        sim.add_argument("--json", type=Path, help="write metrics and settings as JSON")
        sim.add_argument("--plot", type=Path, help="write a PNG of tracking, error and torque")
        sim.add_argument("--quiet", action="store_true", help="no progress lines on stderr")

    if only in (None, "paper"):
        paper = sub.add_parser(
            "paper",
            help="reproduce the paper: Table 1, Figures 2-13, report.md with the ablation",
            description="Runs conventional TDC, the adaptive-gain sliding-mode TDC and the "
            "proposed velocity-free control with the paper's gains on eq. (48) as printed, and "
            "writes table1.csv/.md, fig02.png ... fig13.png, ablation.csv, runs.json and "
            "report.md into --out. Deterministic. A controller that diverges is reported as "
            "diverged, with its time; the rest still completes.",
            epilog=EPILOG,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        paper.add_argument("--out", type=folder, default=Path("out/paper"), help="output directory")
        paper.add_argument("--time", type=float, default=TIME, help="horizon of every run (s)")
        _switches(paper, {
            "--sensitivity": "add Remark 4's study: alpha, beta, psi, k1, k2, k3, gamma x10 "
            "and /10",
            "--noise": "add the sensor study: 4096-count encoder and Gaussian noise on q, "
            "differenced TDC against the velocity-free control",
            "--tuned": "add the like-for-like comparison: each controller tuned by 'symtdc tune' "
            "with the same budget and objective under encoder + noise sensing (tuned.md, "
            "tuned.csv, pareto.png); resumes from the tune_* folders in --out",
            "--quick": "with --tuned: the small CI budget (about 1 min)",
            "--quiet": "no progress lines on stderr",
        })  # fmt: skip

    if only in (None, "model"):
        from symtdc.cli.args import add_options
        from symtdc.models.checks import Box
        from symtdc.models.urdf.robots import ROBOT_NAMES

        model = sub.add_parser("model", help="model checks and comparisons")
        msub = model.add_subparsers(dest="model_command", required=True, metavar="SUBCOMMAND")
        chk = msub.add_parser(
            "check",
            help="check M SPD, Mdot - 2C skew, power balance, G conservative; compare two models",
            description="Property checks over a sampled box of states, and an entry-by-entry "
            "comparison with a second model (--against).",
            epilog=EPILOG,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        chk.add_argument(
            "--model",
            default="printed",
            metavar="MODEL",
            help=f"model to check: {', '.join(MODEL_NAMES)} or urdf:PATH (docs/robots.md)",
        )
        chk.add_argument(
            "--robot",
            choices=ROBOT_NAMES,
            default=None,
            help="check a robot of example-robot-data instead of --model",
        )
        chk.add_argument(
            "--against",
            default=None,
            metavar="MODEL",
            help="second model for the entry-by-entry comparison (same names as --model)",
        )
        chk.add_argument(
            "--links", type=int, default=LINKS, help="number of links (planar; a URDF has its own)"
        )
        add_options(chk, Box)
        add_sets(
            chk,
            "override a parameter of --model (planar: m, l, lc, I, g, Fc, Fv; URDF: Fc, Fv, "
            "payload_m, payload_c, payload_I, g); repeatable",
        )
        add_json_report(chk)
        _switches(chk, {"--strict": "exit 3 when a property fails or the models differ"})
    for module in dict.fromkeys(m for m, _ in COMMANDS.values()):  # imported on use: cvxpy, ...
        if only is None or (only in COMMANDS and COMMANDS[only][0] == module):
            importlib.import_module(module).add_parser(sub)
    if only in (None, "study"):
        _add_study_parser(sub)
    return top


def _switches(p: argparse.ArgumentParser, helps: dict[str, str]) -> None:
    """An on/off option (``store_true``) for each flag, with its help."""
    for flag, text in helps.items():
        p.add_argument(flag, action="store_true", help=text)


def _add_study_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    study = sub.add_parser("study", help="studies beyond the paper (docs/mujoco.md)")
    ssub = study.add_subparsers(dest="study_command", required=True, metavar="STUDY")
    um = ssub.add_parser(
        "unmodeled",
        help="every controller on the MuJoCo Panda, nominal and with unmodeled dynamics",
        description="Runs each controller's default Panda scenario on the MuJoCo plant, "
        "nominal and with damping 1 N m s/rad, armature 0.1 kg m^2, friction loss 0.5 N m "
        "per joint and a 2 kg payload, and writes unmodeled.csv, unmodeled.md and "
        f"unmodeled.png into --out (needs {MUJOCO_HINT}).",
        epilog=EPILOG,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    um.add_argument("--out", type=folder, default=Path("out/unmodeled"), help="output directory")
    um.add_argument("--time", type=float, default=TIME, help="horizon of every run (s)")
    um.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


ROOT = "symtdc"


class _Stamped(logging.Formatter):
    """``[  1.23 s] message``: seconds since :func:`configure` was called."""

    def __init__(self) -> None:
        super().__init__()
        self.t0 = time.perf_counter()

    def format(self, record: logging.LogRecord) -> str:
        return f"[{time.perf_counter() - self.t0:6.2f} s] {record.getMessage()}"


class _Stderr(logging.StreamHandler):  # type: ignore[type-arg]
    """A handler on whatever ``sys.stderr`` is at the time of each record (so pytest's
    capture and redirections see it), that never raises on a closed stream."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        try:
            super().emit(record)
        except (OSError, ValueError):  # stderr closed: nothing to tell
            pass


def configure(quiet: bool = False) -> logging.Logger:
    """Send the ``symtdc`` loggers' records to stderr, one line each, prefixed with the
    seconds since this call; with ``quiet`` (``--quiet``), only warnings and errors."""
    logger = logging.getLogger(ROOT)
    for old in [h for h in logger.handlers if isinstance(h, _Stderr)]:
        logger.removeHandler(old)
    handler = _Stderr()
    handler.setFormatter(_Stamped())
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False
    return logger


def as_tool_notes() -> None:
    """Show every later warning as ``symtdc: note: <first line of its message>``."""
    seen: set[str] = set()

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        text = str(message).strip().splitlines()
        note = text[0] if text else category.__name__
        if note in seen:
            return
        seen.add(note)
        stream: Any = file if file is not None else sys.stderr
        try:
            print(f"symtdc: note: {note}", file=stream)
        except (OSError, ValueError):  # stderr closed: nothing to tell
            pass

    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``symtdc`` console script."""
    as_tool_notes()  # a library's warning, if one is left, as one line of ours
    args = _parser(argv).parse_args(argv)
    configure(quiet=bool(getattr(args, "quiet", False)))  # the library's messages, on stderr
    if any(getattr(args, k, None) for k in ("gains", "observer_gains", "gains_file")):
        setattr(args, GIVEN, given_dests(_parser(argv), argv))  # what the file may not fill
    try:
        if args.command in COMMANDS:  # imported on use: cvxpy, codegen, dask, ...
            module, name = COMMANDS[args.command]
            return getattr(importlib.import_module(module), name)(args)
        own = {"simulate": _simulate, "paper": _paper, "study": _study}
        return own.get(args.command, _model_check)(args)
    except SymtdcInputError as exc:
        print(f"symtdc: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except InfeasibleGainsError as exc:
        print(f"symtdc: refusing: {exc}", file=sys.stderr)
        return EXIT_VIOLATION
    except KeyboardInterrupt:  # Ctrl-C outside a sweep (which reports what it saved)
        print("symtdc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of stdout went away (symtdc ... | head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error at exit
        return EXIT_FAILED
    except OSError as exc:  # a write that failed after the run (a full disk): one line
        where = f"cannot write {exc.filename}: " if exc.filename else ""
        print(f"symtdc: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED


def _certify(
    args: argparse.Namespace, resolved: Resolved, gf: GainsFile | None, changes: list[str]
) -> tuple[int | None, dict[str, object]]:
    """``--require-lmi`` and ``--require-tde``, and the re-check of the certificates the
    gains file records when this run leaves its loop; an exit code to stop with (or None)
    and the certificate records of this run's scenario. Lemma 1 is the rule of ``symtdc
    tune``'s constraint too (:func:`symtdc.lmi.run_check.run_lemma1`), Lemma 2 that of
    codegen's release gate (:func:`symtdc.codegen.gate.run_lemma2`)."""
    from symtdc.certificates import lemma1_record, lemma2_record, recorded

    claims = recorded(gf) if changes else {}
    has_observer = resolved.velocity == "observer"
    if args.require_lmi and not has_observer:
        raise SymtdcInputError("--require-lmi: the run has no observer (velocity 'observer')")
    certs: dict[str, object] = {}

    def verdict(kind: str, required: bool, report: Any) -> int | None:
        if kind in claims:
            print(f"symtdc: re-checked for this run: {report.summary()}", file=sys.stderr)
        if required and not report.holds:  # every input checked before CasADi work
            print(f"symtdc: refusing to run: {report.summary()}", file=sys.stderr)
            return EXIT_VIOLATION
        return None

    if args.require_lmi or ("lemma1" in claims and has_observer):
        from symtdc.lmi.errors import SolverError
        from symtdc.lmi.run_check import run_lemma1

        try:
            rep = run_lemma1(resolved)(resolved.gains)
        except SolverError as exc:  # undecided: neither certified nor refused, as lmi check
            print(f"symtdc: solver failure: {exc}", file=sys.stderr)
            if args.require_lmi:
                return EXIT_FAILED, certs
        else:
            certs["lemma1"] = lemma1_record(rep)
            if verdict("lemma1", args.require_lmi, rep) is not None:
                return EXIT_VIOLATION, certs
    if args.require_tde or ("lemma2" in claims and "Mbar" in resolved.gains.layout().names):
        from symtdc.codegen.gate import run_lemma2

        rep2 = run_lemma2(resolved)
        certs["lemma2"] = lemma2_record(rep2)
        return verdict("lemma2", args.require_tde, rep2), certs
    return None, certs


def _simulate(args: argparse.Namespace) -> int:
    exp, gf, changes = experiment_and_file(args)
    exp.check_kept()  # before resolve: it samples the reference over the whole horizon
    resolved = exp.resolve()
    outputs = {"--csv": args.csv, "--json": args.json, "--plot": args.plot,
               "--save-gains": args.save_gains}  # fmt: skip
    check_distinct(outputs)
    for label, path in outputs.items():
        if path is not None:  # matplotlib is imported only when a plot is asked for
            check_output_path(label, path, plot_formats() if label == "--plot" else None)
    stop, certs = _certify(args, resolved, gf, changes)
    if stop is not None:
        return stop
    log.info(
        "building %s (%s velocity, %s) and model '%s' (n=%d)", exp.controller,
        resolved.velocity, exp.measurement, resolved.model_spec, resolved.params.n,
    )  # fmt: skip
    status = EXIT_OK
    if resolved.model is not None and "Mbar" in resolved.gains.layout().names:
        from symtdc.lmi.robots import certificate_lines  # Lemma 2, 1, the sampled TDE loop

        print("\n".join(certificate_lines(exp, resolved)))
    # the run's status lines (logged at DEBUG by symtdc.simulation.run), unless --quiet
    run_log = logging.getLogger("symtdc.simulation.run")
    level = run_log.level
    run_log.setLevel(logging.WARNING if args.quiet else logging.DEBUG)
    try:
        result = exp.run(cache=args.cache_dir, resolved=resolved)
    except DivergenceError as exc:
        print(f"symtdc: run failed: {exc}", file=sys.stderr)
        result, status = exc.result, EXIT_FAILED
    except RunInterrupted as exc:  # Ctrl-C between chunks: the samples run are kept
        print(f"symtdc: {exc}; writing the partial outputs", file=sys.stderr)
        result, status = exc.result, EXIT_INTERRUPTED
    finally:
        run_log.setLevel(level)
    log.info("writing outputs")
    _write_outputs(result, args)
    if args.save_gains is not None:
        _save_gains(args.save_gains, exp, resolved, gf, changes, certs, result)
    _print_metrics(result)
    return status


def _save_gains(
    path: Path,
    exp: Experiment,
    resolved: Resolved,
    gf: GainsFile | None,
    changes: list[str],
    certs: dict[str, object],
    result: SimulationResult,
) -> None:
    """The run's gains with its scenario and certificates: those this run checked, those
    of the ``--gains`` file when the run is its loop, and the closed-loop run."""
    from symtdc.certificates import closed_loop_record, recorded
    from symtdc.gains_io import write_gains
    from symtdc.scenario import scenario_of

    provenance: dict[str, object] = {"written_by": "symtdc simulate"}
    if gf is not None:
        provenance["started_from"] = {"file": str(gf.path), "sha256": gf.sha256}
    if exp.sets:
        provenance["sets"] = {k: list(v) for k, v in exp.sets.items()}
    kept = {k: v for k, v in ({} if changes else recorded(gf)).items() if k != "closed_loop"}
    certificates = {**kept, **certs, "closed_loop": closed_loop_record(result, exp.settings.time)}
    write_gains(path, exp.controller, resolved.gains, provenance,
                scenario=scenario_of(exp, resolved), certificates=certificates)  # fmt: skip
    print(f"wrote {path}")


def _paper(args: argparse.Namespace) -> int:
    from symtdc.reproduction import reproduce

    rep = reproduce(args.out, time_s=args.time, sensitivity=args.sensitivity, noise=args.noise,
                    tuned=args.tuned, quick=args.quick)  # fmt: skip
    print((rep.out / "table1.md").read_text())
    for name, o in rep.main.items():
        if o.diverged_at is not None:
            print(f"note: {name} {o.status}")
    print(f"wrote {len(rep.files)} files to {rep.out} in {rep.seconds:.1f} s; see report.md")
    return EXIT_OK


def _study(args: argparse.Namespace) -> int:
    from symtdc.simulation.plant import require_mujoco

    require_mujoco()
    from symtdc.reproduction.unmodeled import study_unmodeled

    files = study_unmodeled(args.out, time=args.time)
    print(files[1].read_text())
    for f in files:
        print(f"wrote {f}")
    return EXIT_OK


def _write_outputs(result: SimulationResult, args: argparse.Namespace) -> None:
    if args.csv:
        print(f"wrote {result.to_csv(args.csv)}")
    if args.json:
        print(f"wrote {result.to_json(args.json)}")
    if args.plot:
        result.plot(args.plot)
        print(f"wrote {args.plot}")


def _print_metrics(result: SimulationResult) -> None:
    n = result.n
    head = "metric".ljust(12) + "".join(f"joint {i + 1}".rjust(14) for i in range(n))
    print(head)
    for key in METRIC_DOCS:
        print(key.ljust(12) + "".join(f"{x:14.6g}" for x in result.metrics[key]))
    if result.diverged_at is not None:
        print(f"diverged at t = {result.diverged_at:.6g} s ({result.t.size} samples kept)")


def _model_check(args: argparse.Namespace) -> int:
    from symtdc.models import ROBOT_PREFIX, check_spec, default_params, load_model
    from symtdc.models.checks import check_report

    if args.robot is not None and args.model != "printed":
        raise SymtdcInputError(f"--robot {args.robot} and --model {args.model}: give one of them")
    spec = check_spec(ROBOT_PREFIX + args.robot if args.robot else args.model)
    against = check_spec(args.against) if args.against else None
    from symtdc.cli.declared import build
    from symtdc.models.checks import Box

    box = build(Box, args)
    if "printed" in (spec, against) and args.links != LINKS:
        raise SymtdcInputError(f"--links: model 'printed' is a 2-link arm, got {args.links}")
    check_json(args.json)
    sets = parse_sets(args.sets or [])
    planar = spec in MODEL_NAMES
    model = load_model(spec, args.links if planar else None)
    params = apply_overrides(sets, params=default_params(model)).params
    if not planar and args.links != LINKS:
        raise SymtdcInputError(f"--links: {spec} has its own {model.n} joints; drop --links")
    other = other_params = None
    if against is not None:
        other = load_model(against, model.n if against in MODEL_NAMES else None)
        other_params = default_params(other)
    report = check_report(model, params, box, other, other_params)
    emit(args.json, report.as_dict(), _check_text(report.as_dict()))
    return EXIT_VIOLATION if (args.strict and not report.clean) else EXIT_OK


def _check_text(report: dict[str, Any]) -> str:
    """``model check``'s report as text: each property per model, then the differences."""
    lines = []
    for name, checks in report["checks"].items():
        lines.append(f"model '{name}':")
        for c in checks:
            mark = "ok  " if c["passed"] else "FAIL"
            lines.append(f"  {mark} {c['name']:<26} worst {c['worst']:.3e} "
                         f"(tol {c['tolerance']:.0e})  {c['detail']}")  # fmt: skip
    if "differences" in report:
        diffs = report["differences"]
        lines.append(f"entries of '{report['model']}' that differ from '{report['against']}': "
                     f"{', '.join(d['entry'] for d in diffs) or 'none'}")  # fmt: skip
        lines += [f"  {d['entry']:<5} max |diff| {d['max_abs_diff']:.4g}  relative "
                  f"{d['max_rel_diff']:.3g}  on {100 * d['fraction_of_samples']:.0f}% of samples"
                  for d in diffs]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
