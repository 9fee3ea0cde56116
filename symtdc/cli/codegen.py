"""``symtdc codegen``: export, build, verify, run on the emulated MCU, report.

Thin: parse, check every input and the tools a run needs before any work, run the
release gate (:mod:`symtdc.codegen.gate`), call the library, print. Exit codes as
``symtdc``: 0 ok, 1 a build or a tool run that failed, 2 bad input or a missing tool (the
message names the Debian package), 3 a check that failed: the release gate (unless
``--allow-uncertified``), ``--verify`` (the C against the Function, the replay, the
recorded loop) or ``--pil`` (a loop that diverged, a deviation beyond the tolerance).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from symtdc import _validate as v
from symtdc._outputs import check_output_path, write_atomic
from symtdc.cli.args import add_options, file_scenario, folder, read_options
from symtdc.cli.declared import build, export_sensing_option
from symtdc.cli.main import EXIT_FAILED, EXIT_INPUT, EXIT_OK, EXIT_VIOLATION
from symtdc.cli.report import check_json
from symtdc.codegen.ctext import APPROX_FUNCTIONS
from symtdc.codegen.errors import BuildError, TargetRunError, ToolchainNotFoundError
from symtdc.codegen.export import export_controller
from symtdc.codegen.gate import release_gate
from symtdc.codegen.options import TARGETS, ExportOptions, default_measurement
from symtdc.controllers import CONTROLLER_NAMES
from symtdc.defaults import TIME
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.experiment import Experiment
from symtdc.models.urdf.robots import ROBOT_NAMES
from symtdc.simulation import SimSettings

OPT_LEVELS: tuple[str, ...] = ("O2", "Os", "O3")
EPILOG = (
    "Exit codes: 0 ok, 1 a build or tool run failed, 2 bad input or missing tool, 3 a "
    "check failed: the release gate (host closed loop of the export, Lemma 1 and Lemma 2; "
    "nothing is written unless --allow-uncertified), --verify, or --pil (a diverged loop "
    "or a deviation beyond the tolerance). "
    "Tools: gcc (host), gcc-arm-none-eabi and libnewlib-arm-none-eabi (Cortex-M4F), "
    "qemu-system-arm (mps2-an386). See docs/codegen.md."
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``codegen`` command (and ``codegen report``) to ``symtdc``'s subparsers."""
    p = subparsers.add_parser(
        "codegen",
        help="generate C for a controller; verify it on the host; run it on an emulated "
        "Cortex-M4F (processor in the loop); footprint report",
        description="Generate C99 for a registered controller (CasADi kernel plus a named "
        "C API with a checked step), build it for the host or a Cortex-M4F, prove it "
        "against the CasADi Function (--verify), run the paper's closed loop on QEMU's "
        "mps2-an386 (--pil). The controller is the one 'symtdc simulate' runs with the same "
        "options (--gains, --set, --measurement, --delay-steps, ...); --pil compares with "
        "that simulation. 'symtdc codegen report' measures every controller.",
        epilog=EPILOG,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_options(p, Experiment)
    p.set_defaults(controller=None)  # the codegen defaults of two experiment options
    next(a for a in p._actions if a.dest == "controller").help = (
        "controller to export (required, unless --gains names a file)"
    )
    export_sensing_option(
        p, "what the C reads: 'ideal' (q, and dq / ddq_prev where the law needs them) or "
        "'difference' (q only; differences of q and their history in the C state); default: "
        "the --gains file's, else the controller's export sensing",
    )  # fmt: skip
    p.add_argument("--out", type=folder, help="folder for the generated files (created)")
    p.add_argument(
        "--allow-uncertified",
        action="store_true",
        help="write the export even when the release gate fails (the host closed loop of "
        "the export diverges, or Lemma 1 or Lemma 2 fails); the manifest records it as "
        "uncertified with the gate's findings; also takes a --gains file marked infeasible",
    )
    add_options(p, ExportOptions)
    p.add_argument(
        "--target", choices=TARGETS, default="host", help="build with host gcc or arm-none-eabi-gcc"
    )
    p.add_argument(
        "--verify",
        action="store_true",
        help="host proof against the CasADi Function (random inputs and a recorded "
        "trajectory, non-finite inputs); with --target cortex-m4f also a bit-exact replay "
        "on QEMU and the instructions per step",
    )
    p.add_argument(
        "--pil", action="store_true", help="run the closed loop on the emulated Cortex-M4F"
    )
    p.add_argument("--pil-time", type=float, default=TIME, help="PIL horizon (s)")
    p.add_argument(
        "--samples", type=int, default=1000, help="steps of the recorded trajectory (--verify)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random inputs (--verify)")
    p.add_argument("--json", type=Path, default=None, help="write a JSON summary")
    sub = p.add_subparsers(dest="codegen_command", metavar="SUBCOMMAND")
    rep = sub.add_parser(
        "report",
        help="footprint of every controller in float and double, runtime and baked gains",
        description="Flash, RAM, stack, work arrays, instructions per step on the emulated "
        "M4 (QEMU -icount) and CasADi operation counts, as markdown and JSON.",
        epilog=EPILOG,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    rep.add_argument(
        "--controllers",
        default=",".join(CONTROLLER_NAMES),
        help="comma-separated controller names",
    )
    rep.add_argument(
        "--markdown", dest="report_markdown", type=Path, default=None, help="markdown output"
    )
    rep.add_argument("--json", dest="report_json", type=Path, default=None, help="JSON output")
    rep.add_argument(
        "--samples", dest="report_samples", type=int, default=200, help="steps replayed"
    )
    rep.add_argument("--opt", choices=OPT_LEVELS, default="O2", help="gcc optimization level")
    rep.add_argument(
        "--robot",
        dest="report_robot",
        choices=ROBOT_NAMES,
        default=None,
        help="build the controllers for this robot (its n and scenario gains)",
    )
    rep.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``symtdc codegen`` (or ``codegen report``) and return the exit code."""
    try:  # bad input: one line, exit 2, by symtdc.cli.main
        if getattr(args, "codegen_command", None) == "report":
            return _report(args)
        return _export(args)
    except ToolchainNotFoundError as exc:
        print(f"symtdc: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except (BuildError, TargetRunError) as exc:
        text = str(exc).strip()
        line = text.splitlines()[0] if text else type(exc).__name__
        print(f"symtdc: codegen failed: {line}", file=sys.stderr)
        return EXIT_FAILED


def _experiment(args: argparse.Namespace) -> Any:
    """The :class:`~symtdc.experiment.Experiment` the options describe (as simulate's),
    with the ``--gains`` file's loop for the options not given (its h and horizon too)."""
    fields = read_options(args, Experiment)
    fields["controller"] = args.controller or "tdc"  # the file's when not given
    fields["measurement"] = args.measurement or "ideal"  # see below when not given
    # codegen's options are the experiment's own fields (its --seed and --samples are
    # those of --verify, not the run's); a --gains file's loop fills the rest
    own = {f.name for f in dataclasses.fields(Experiment)}
    exp, gf, _ = file_scenario(Experiment.from_fields(**fields), args, only=own)
    if args.measurement is None and "measurement" not in ((gf and gf.scenario) or {}):
        exp = exp.replace(measurement=default_measurement(exp.controller))
    return exp


def _check_out_dir(label: str, path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{label}: {str(path)!r} exists and is not a folder")
    try:  # in the nearest existing folder (a file there fails too), created nowhere
        with tempfile.TemporaryFile(dir=next(p for p in (path, *path.parents) if p.exists())):
            pass
    except OSError:
        raise ParameterError(f"{label}: cannot create or write {str(path)!r}") from None


def _export(args: argparse.Namespace) -> int:
    from symtdc.codegen.toolchain import ArmToolchain, host_gcc, qemu_arm

    if (args.controller is None and args.gains is None) or args.out is None:
        raise ParameterError(
            "codegen: --controller (or --gains) and --out are required (or use 'report')"
        )
    v.positive_int("--samples", args.samples)
    if args.seed < 0:
        raise ParameterError(f"--seed: expected an integer >= 0, got {args.seed}")
    options = build(ExportOptions, args)
    experiment = _experiment(args)
    resolved = experiment.resolve()
    _check_out_dir("--out", args.out)
    check_json(args.json)
    arm = args.target == "cortex-m4f"  # the tools the run needs, before any work
    if args.target == "host" or args.verify or args.pil:
        host_gcc()
    if arm or args.pil:
        ArmToolchain.find()
    if args.pil or (args.verify and arm):
        qemu_arm()

    if args.pil:
        SimSettings(time=args.pil_time, h=resolved.settings.h)  # validates the horizon
    gate = release_gate(experiment, resolved)
    print("\n".join(gate.lines()))
    summary: dict[str, Any] = {"gate": gate.as_dict()}
    if not gate.passed and not args.allow_uncertified:
        summary["failures"] = gate.failures
        _write_summary(args.json, summary)
        for msg in gate.failures:
            print(f"symtdc: codegen refused: {msg}", file=sys.stderr)
        print(
            f"symtdc: codegen refused: the release gate failed; nothing written to {args.out} "
            "(--allow-uncertified writes it, marked uncertified in the manifest)",
            file=sys.stderr,
        )
        return EXIT_VIOLATION
    controller, model, res = experiment.build(resolved)
    gf = resolved.gains_file
    source = None if gf is None else {"file": str(gf.path), "sha256": gf.sha256}
    release = {
        "certified": gate.passed,
        "allow_uncertified": bool(args.allow_uncertified),
        "gate": gate.as_dict(),
    }
    export = export_controller(controller, args.out, options, gains_file=source, release=release)
    if not gate.passed:
        print(f"UNCERTIFIED export (--allow-uncertified): {'; '.join(gate.failures)}")
    summary["export"] = export.manifest
    summary["files"] = {k: str(v) for k, v in export.files.items()}
    print(f"wrote {args.out}: " + ", ".join(sorted(p.name for p in export.files.values())))
    build_for = _build_host if args.target == "host" else _build_m4f
    failures = build_for(export, summary)
    if args.verify:
        failures += _verify(export, args, summary, model, res)
    if args.pil:
        failures += _pil(export, args, summary, model, res)
    summary["failures"] = failures
    _write_summary(args.json, summary)
    for msg in failures:
        print(f"symtdc: codegen failed: {msg}", file=sys.stderr)
    return EXIT_VIOLATION if failures else EXIT_OK


def _write_summary(path: Path | None, summary: dict[str, Any]) -> None:
    """``--json``: the summary of the export, written and named (nothing without a path)."""
    if path is not None:
        write_atomic(path, json.dumps(summary, indent=2, default=str) + "\n")
        print(f"wrote {path}")


def _build_host(export: Any, summary: dict[str, Any]) -> list[str]:
    from symtdc.codegen.host import build_shared

    lib = build_shared(
        export.c_sources,
        export.directory / "build" / f"lib{export.prefix}.so",
        export.options.is_float,
    )
    print(f"host build (gcc, -Werror -pedantic -ffp-contract=off): {lib}")
    summary["host_library"] = str(lib)
    return []


def _build_m4f(export: Any, summary: dict[str, Any]) -> list[str]:
    from symtdc.codegen.toolchain import compile_controller, double_symbols

    obj = compile_controller(
        export.c_sources, export.directory / "build-m4f", export.prefix, export.options.is_float
    )
    doubles = double_symbols(obj.undefined)
    s = obj.sections
    print(
        f"Cortex-M4F object {obj.path.name}: .text {s['.text']} B, .rodata {s['.rodata']} B, "
        f".data {s['.data']} B, .bss {s['.bss']} B; stack {obj.stack} B (static)"
    )
    print(f"  needs: {', '.join(obj.undefined) or 'nothing'}")
    bad = []
    if export.options.is_float:
        print(f"  float purity (nm): {'ok' if not doubles else 'FAILED: ' + ', '.join(doubles)}")
        if doubles:
            bad.append(f"float purity: {obj.path} needs double symbols {', '.join(doubles)}")
    summary["cortex_m4f"] = {
        "object": str(obj.path),
        "sections": s,
        "stack": obj.stack,
        "undefined": list(obj.undefined),
        "double_symbols": doubles,
    }
    return bad


def _verify(
    export: Any, args: argparse.Namespace, summary: dict[str, Any], model: Any, res: Any
) -> list[str]:
    """--verify on the closed loop of ``model``, ``res.params`` and ``res.reference``."""
    from symtdc.codegen.host import verify_host
    from symtdc.codegen.replay import record, replay

    rec = record(
        export.controller, model, res.params, samples=args.samples, reference=res.reference
    )
    report = verify_host(export, rec, seed=args.seed, build_dir=export.directory / "build")
    print("\n".join(report.lines()))
    summary["verify"] = {"ok": report.ok, "trajectory_steps": rec.samples}
    bad = [] if report.ok else [f"verify: the C of {export.directory} disagrees with the Function"]
    if rec.samples < args.samples:  # the recording stops where the host loop diverged
        t = rec.samples * export.controller.h
        print(f"  recorded trajectory: the host closed loop diverged at t = {t:.6g} s")
        summary["verify"]["diverged_at"] = t
        bad.append(
            f"verify: the host closed loop of the recording diverged at t = {t:.6g} s "
            f"({rec.samples} of {args.samples} steps)"
        )
    if args.target == "cortex-m4f":
        rep = replay(export, rec, export.directory / "build-replay")
        ins = rep.instructions()
        same = "bit-identical" if rep.identical else f"DIFFERENT from step {rep.first_difference}"
        libm = sorted(export.kernel.math_functions & APPROX_FUNCTIONS)
        if not rep.identical and libm and not export.options.is_float:
            same += (
                f" (the double kernel calls libm {', '.join(libm)}, whose last bit glibc and "
                "newlib need not agree on; --real float uses portable math)"
            )
        print(
            f"replay of {rec.samples} recorded steps, MCU vs host build: {same}"
            f"; instructions per step on the M4 min/mean/max {ins['min']}/{ins['mean']:.1f}/"
            f"{ins['max']}; stack used {rep.mcu.stack_bytes()} B (measured)"
        )
        summary["replay"] = {"identical": rep.identical, "instructions": ins}
        if not rep.identical:
            bad.append(
                f"replay: MCU and host builds differ from step {rep.first_difference} "
                f"(programs in {export.directory / 'build-replay'})"
            )
    return bad


def _pil(
    export: Any, args: argparse.Namespace, summary: dict[str, Any], model: Any, res: Any
) -> list[str]:
    from symtdc.codegen.pil import PIL_ATOL, PIL_RTOL, PilSettings, run_pil

    settings = PilSettings(time=args.pil_time, model_params=res.params, reference=res.reference)
    result = run_pil(export, model, export.directory / "build-pil", settings)
    div = result.diverged_at
    same = "yes" if result.mcu_matches_host else "NO"
    if not result.mcu_matches_host and not result.same_bytes_required:
        same = "no (not required: double and libm builds use each platform's sin and cos)"
    print(
        f"processor in the loop ({export.options.real}, QEMU mps2-an386, {args.pil_time:g} s): "
        f"{result.mcu.samples} samples, "
        + ("bounded" if div["mcu"] is None else f"diverged at t = {div['mcu']:.6g} s")
        + f"; host simulation {result.simulation.samples} samples, "
        + ("bounded" if div["simulation"] is None else f"diverged at t = {div['simulation']:.6g} s")
        + f"; same bytes as the host build: {same}"
    )
    print(f"  {'joint':<6}{'e_abs_max MCU':>16}{'host double':>16}{'|diff|':>12}{'tolerance':>12}")
    for i in range(export.controller.n):
        print(
            f"  {i + 1:<6}{result.mcu.e_abs_max[i]:16.9g}{result.simulation.e_abs_max[i]:16.9g}"
            f"{result.deviation[i]:12.3e}{result.tolerance[i]:12.3e}"
        )
    print(
        f"  tolerance {PIL_RTOL:g} e_abs_max + {PIL_ATOL:g} rad (docs/codegen.md): "
        + (
            "within"
            if result.within_tolerance
            else "not judged (a loop diverged)"
            if any(t is not None for t in div.values())
            else "FAILED"
        )
        + f"; PIL {'passed' if result.passed else 'FAILED'}"
    )
    summary["pil"] = result.as_dict()
    return [] if result.failure is None else [result.failure]


def _report(args: argparse.Namespace) -> int:
    from symtdc.codegen.benchmark import footprint_report, to_markdown, write_report

    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONTROLLER_NAMES]
    if unknown or not names:
        raise UnknownNameError(
            f"--controllers: unknown {unknown or names}; expected names from "
            f"{list(CONTROLLER_NAMES)}"
        )
    v.positive_int("--samples", args.report_samples)
    for label, path in (("--markdown", args.report_markdown), ("--json", args.report_json)):
        if path is not None:
            check_output_path(label, path)
    opt = (f"-{args.opt}",)
    rows = footprint_report(names, args.report_samples, opt, robot=args.report_robot)
    write_report(rows, args.report_markdown, args.report_json, opt)
    print(to_markdown(rows, opt), end="")
    for label, path in (("markdown", args.report_markdown), ("JSON", args.report_json)):
        if path is not None:
            print(f"wrote {label} {path}")
    return EXIT_OK
