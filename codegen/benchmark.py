"""The C generator's figures: footprint of every controller on a Cortex-M4F, and the
processor-in-the-loop run of each against the host double simulation.

1. ``symtdc codegen report`` for every registered controller, float and double,
   runtime and baked gains: flash, RAM, stack, work arrays, instructions per step on
   QEMU's mps2-an386 (``-icount``), CasADi operation counts;
2. the paper's 10 s closed loop in float on the emulated M4F for every controller:
   e_abs_max per joint against ``symtdc.simulation.simulate``, the deviation and the
   tolerance, and whether the MCU printed the same bytes as the host float build.

Instruction counts and sizes are deterministic (no timing of the shared machine).
Writes markdown and JSON into ``--out``.

    python -m symtdc.codegen.benchmark [--out out/codegen] [--samples 200]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from symtdc.codegen import flags, toolchain
from symtdc.codegen.export import export_controller
from symtdc.codegen.kernel import op_count
from symtdc.codegen.options import ExportOptions, default_measurement
from symtdc.codegen.pil import PIL_ATOL, PIL_RTOL, PilSettings, run_pil
from symtdc.codegen.replay import record, replay
from symtdc.controllers import CONTROLLER_NAMES, build_controller
from symtdc.errors import ParameterError
from symtdc.models import build_model

log = logging.getLogger(__name__)

#: the issue's targets for the velocity-free control (controller and observer), float,
#: runtime gains
TARGETS: dict[str, int] = {"instructions": 1000, "flash": 4096, "stack": 256}
TARGET_CONTROLLER = "velocity-free"


@dataclass(frozen=True)
class FootprintRow:
    """One controller in one build."""

    controller: str
    measurement: str
    real: str
    gains: str
    text: int
    rodata: int
    data: int
    bss: int
    flash: int
    ram: int
    stack: int
    stack_measured: int
    stack_external: list[str]
    work_arg: int
    work_res: int
    work_iw: int
    work_w: int
    instructions_min: int
    instructions_mean: float
    instructions_max: int
    replay_steps: int
    replay_bit_exact: bool
    casadi_ops: int
    casadi_instructions: int
    step_ops: int
    double_symbols: list[str]
    libm: list[str]
    #: the robot of example-robot-data the controller was built for ("" for the paper's arm)
    robot: str = ""
    n: int = 2


def measure(
    name: str,
    options: ExportOptions,
    workdir: Path,
    samples: int = 200,
    model: str = "printed",
    opt: tuple[str, ...] = flags.OPT,
    robot: str | None = None,
) -> FootprintRow:
    """Export, build and run one controller in one build, and measure it (with the
    measurement ``symtdc codegen`` exports it with by default).

    With ``robot``, the controller is built for that robot of example-robot-data (its n
    and its scenario's gains) and the recorded sequence comes from its closed loop.
    """
    measurement = default_measurement(name)
    if robot is None:
        controller = build_controller(name, measurement=measurement)
        rec_model, params, reference = build_model(model), None, None
    else:
        from symtdc.experiment import Experiment

        controller, rec_model, res = Experiment(
            controller=name, robot=robot, measurement=measurement
        ).build()
        params, reference = res.params, res.reference
    export = export_controller(controller, workdir / "src", options)
    obj = toolchain.compile_controller(
        export.c_sources, workdir / "obj", export.prefix, options.is_float, opt
    )
    rec = record(controller, rec_model, params, samples=samples, reference=reference)
    rep = replay(export, rec, workdir / "replay", opt)
    k = export.kernel
    return FootprintRow(
        controller=name,
        measurement=measurement,
        real=options.real,
        gains="baked" if options.bake_gains else "runtime",
        **{section[1:]: size for section, size in obj.sections.items()},
        flash=obj.flash,
        ram=obj.ram,
        stack=obj.stack,
        stack_measured=int(rep.mcu.stack_bytes() or 0),
        stack_external=list(obj.external_calls),
        **{f"work_{key}": size for key, size in asdict(k.sizes).items()},
        **{f"instructions_{key}": count for key, count in rep.instructions().items()},
        replay_steps=rec.samples,
        replay_bit_exact=rep.identical,
        casadi_ops=k.ops.arithmetic,
        casadi_instructions=k.ops.instructions,
        step_ops=op_count(controller.step).arithmetic,
        double_symbols=toolchain.double_symbols(obj.undefined),
        libm=sorted(s for s in obj.undefined if s not in ("memcpy", "memset")),
        robot=robot or "",
        n=controller.n,
    )


def footprint_report(
    names: Sequence[str] | None = None,
    samples: int = 200,
    opt: tuple[str, ...] = flags.OPT,
    robot: str | None = None,
) -> list[FootprintRow]:
    """Measure every controller (the registry by default) in the four builds (for a
    robot of example-robot-data with ``robot``); one INFO line per build measured. The
    report (``symtdc codegen report``) says what the controller code costs on a
    Cortex-M4F:

    * flash and RAM: .text, .rodata, .data, .bss of the controller code alone, from
      ``arm-none-eabi-size`` on its object (API and kernel, partially linked with
      ``--gc-sections`` from the API's functions, :mod:`codegen.toolchain`);
    * stack, twice: statically, the step's frame plus the deepest chain of frames it
      calls within the object, from ``-fstack-usage`` and ``-fcallgraph-info=su`` (libm
      and libgcc callees are named, their frames not counted); and measured on the
      emulated M4 by painting the stack (touched words only, libm and libgcc included);
    * work-array sizes of the CasADi kernel;
    * instructions per step on the emulated M4 (QEMU ``-icount``, :mod:`codegen.replay`),
      over a recorded closed-loop input sequence: min, mean, max;
    * the CasADi operation count of the kernel, and of the contract's step Function;
    * float purity: the double-precision symbols the object needs (none for float).

    Raises
    ------
    ParameterError
        When a name is given twice (it would be measured, and listed, twice).
    """
    twice = sorted({x for x in names or () if list(names or ()).count(x) > 1})
    if twice:
        raise ParameterError(f"--controllers: {', '.join(twice)} given twice; name each once")
    toolchain.ArmToolchain.find()  # a missing tool fails here, before any work, naming its package
    toolchain.qemu_arm()
    toolchain.host_gcc()
    rows = []
    for name in names or CONTROLLER_NAMES:
        for real in ("float", "double"):
            for bake in (False, True):
                options = ExportOptions(real=real, bake_gains=bake)  # type: ignore[arg-type]
                log.info("measuring %s %s", name, options.tag())
                with tempfile.TemporaryDirectory(prefix="symtdc-fp-") as tmp:
                    rows.append(measure(name, options, Path(tmp), samples, opt=opt, robot=robot))
    return rows


def targets(rows: Sequence[FootprintRow]) -> list[dict[str, Any]]:
    """The issue's targets against the velocity-free control, float, runtime gains."""
    out = []
    for row in rows:
        if (row.controller, row.real, row.gains) != (TARGET_CONTROLLER, "float", "runtime"):
            continue
        if row.robot:  # the targets are the paper's arm's
            continue
        for key, value in (
            ("instructions", row.instructions_max),
            ("flash", row.flash),
            ("stack", max(row.stack, row.stack_measured)),
        ):
            limit = TARGETS[key]
            out.append({"target": key, "limit": limit, "value": value, "met": value <= limit})
    return out


def to_json(rows: Sequence[FootprintRow], opt: tuple[str, ...] = flags.OPT) -> dict[str, Any]:
    """Plain-JSON report."""
    return {
        "board": "QEMU mps2-an386 (Cortex-M4F)",
        "cflags": [*flags.CORTEX_M4F, *flags.c_flags(True, opt=opt)],
        "rows": [asdict(r) for r in rows],
        "targets": targets(rows),
    }


HEADER = (
    "controller", "meas.", "real", "gains", ".text", ".rodata", ".data", ".bss", "flash",
    "stack static/measured", "work arg/res/iw/w", "instr/step min/mean/max",
    "CasADi ops kernel/step", "replay bit-exact", "double symbols",
)  # fmt: skip


def to_markdown(rows: Sequence[FootprintRow], opt: tuple[str, ...] = flags.OPT) -> str:
    """Markdown tables of the report."""
    lines = [
        "# Footprint on a Cortex-M4F",
        "",
        f"arm-none-eabi-gcc {' '.join([*flags.CORTEX_M4F, *opt, *flags.FP])}; controller "
        "code alone (API + kernel, `--gc-sections`); instructions per step counted on QEMU "
        "mps2-an386 with `-icount`, over a recorded closed-loop sequence (docs/codegen.md).",
        "",
        "| " + " | ".join(HEADER) + " |",
        "|" + "|".join("---:" if h[0] in ".fsi" else "---" for h in HEADER) + "|",
    ]
    for r in rows:
        cells = [
            r.controller + (f" ({r.robot}, n = {r.n})" if r.robot else ""),
            r.measurement,
            r.real,
            r.gains,
            r.text,
            r.rodata,
            r.data,
            r.bss,
            r.flash,
            f"{r.stack}/{r.stack_measured}",
            f"{r.work_arg}/{r.work_res}/{r.work_iw}/{r.work_w}",
            f"{r.instructions_min}/{r.instructions_mean:.0f}/{r.instructions_max}",
            f"{r.casadi_ops}/{r.step_ops}",
            f"{'yes' if r.replay_bit_exact else 'NO'} ({r.replay_steps} steps)",
            ", ".join(r.double_symbols) or "none",
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    tg = targets(rows)
    if tg:
        lines += ["", f"Targets ({TARGET_CONTROLLER}, float, runtime gains):", ""]
        lines += ["| target | limit | measured | met |", "|---|---:|---:|---|"]
        for t in tg:
            unit = {"instructions": "instructions/step (max)", "flash": "B", "stack": "B"}
            lines.append(
                f"| {t['target']} | {t['limit']} {unit[t['target']]} | {t['value']} | "
                f"{'yes' if t['met'] else 'NO, by ' + str(t['value'] - t['limit'])} |"
            )
    return "\n".join(lines) + "\n"


def write_report(
    rows: Sequence[FootprintRow],
    markdown: Path | None,
    json_path: Path | None,
    opt: tuple[str, ...] = flags.OPT,
) -> None:
    """Write the markdown and JSON reports."""
    if markdown is not None:
        markdown.parent.mkdir(parents=True, exist_ok=True)
        markdown.write_text(to_markdown(rows, opt))
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(to_json(rows, opt), indent=2) + "\n")


def pil_table(
    time: float, names: tuple[str, ...] = CONTROLLER_NAMES
) -> tuple[str, list[dict[str, object]]]:
    """PIL of every controller in float, with the measurement codegen exports it with by
    default (velocity-free: difference); markdown and rows."""
    model = build_model("printed")
    lines = [
        "| controller | meas. | joint | e_abs_max MCU (float) | host double | abs. deviation | "
        "rel. deviation | tolerance | MCU = host float build | passed |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    rows = []
    for name in names:
        meas = default_measurement(name)
        c = build_controller(name, measurement=meas)
        with tempfile.TemporaryDirectory(prefix="symtdc-pil-") as tmp:
            ex = export_controller(c, Path(tmp) / "src", ExportOptions(real="float"))
            res = run_pil(ex, model, Path(tmp) / "pil", PilSettings(time=time))
        rows.append({"controller": name, "measurement": meas, **res.as_dict()})
        for i in range(c.n):
            sim = res.simulation.e_abs_max[i]
            note = " (diverged)" if res.simulation.diverged else ""
            lines.append(
                f"| {name}{note} | {meas} | {i + 1} | {res.mcu.e_abs_max[i]:.9g} | {sim:.9g} | "
                f"{res.deviation[i]:.2e} | {res.deviation[i] / max(sim, 1e-300):.2e} | "
                f"{res.tolerance[i]:.2e} | {'yes' if res.mcu_matches_host else 'NO'} | "
                f"{'yes' if res.passed else 'NO (diverged)' if note else 'NO'} |"
            )
    return "\n".join(lines) + "\n", rows


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", type=Path, default=Path("out/codegen"))
    ap.add_argument("--samples", type=int, default=200, help="replayed steps per build")
    ap.add_argument("--time", type=float, default=10.0, help="PIL horizon (s)")
    ap.add_argument(
        "--controllers", default=",".join(CONTROLLER_NAMES), help="comma-separated names"
    )
    args = ap.parse_args()
    names = tuple(n.strip() for n in args.controllers.split(",") if n.strip())
    unknown = [n for n in names if n not in CONTROLLER_NAMES]
    if unknown or not names:
        ap.error(f"--controllers: unknown {unknown or names}; expected {list(CONTROLLER_NAMES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(level=logging.INFO, format="%(message)s")  # footprint's lines
    rows = footprint_report(names, samples=args.samples)
    md = to_markdown(rows)
    pil_md, pil_rows = pil_table(args.time, names)
    md += (
        f"\n# Processor in the loop ({args.time:g} s, float, QEMU mps2-an386)\n\n"
        f"Tolerance: {PIL_RTOL:g} e_abs_max + {PIL_ATOL:g} rad (docs/codegen.md).\n\n" + pil_md
    )
    (args.out / "codegen.md").write_text(md)
    (args.out / "codegen.json").write_text(
        json.dumps({"footprint": to_json(rows), "pil": pil_rows}, indent=2) + "\n"
    )
    print(md)
    print(f"wrote {args.out / 'codegen.md'} and {args.out / 'codegen.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
