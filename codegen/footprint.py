"""The footprint report: for every controller, in float and double, with runtime and
baked gains, what the controller code costs on a Cortex-M4F.

* flash and RAM: .text, .rodata, .data, .bss of the controller code alone, from
  ``arm-none-eabi-size`` on its object (API and kernel, partially linked with
  ``--gc-sections`` from the API's functions, :mod:`codegen.cortexm`);
* stack, twice: statically, the step's frame plus the deepest chain of frames it
  calls within the object, from ``-fstack-usage`` and ``-fcallgraph-info=su`` (libm
  and libgcc callees are named, their frames not counted); and measured on the
  emulated M4 by painting the stack (touched words only, libm and libgcc included);
* work-array sizes of the CasADi kernel;
* instructions per step on the emulated M4 (QEMU ``-icount``, :mod:`codegen.replay`),
  over a recorded closed-loop input sequence: min, mean, max;
* the CasADi operation count of the kernel, and of the contract's step Function;
* float purity: the double-precision symbols the object needs (none for float).
"""

from __future__ import annotations

import json
import logging
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from symtdc.codegen import flags
from symtdc.codegen.cortexm import compile_controller, double_symbols
from symtdc.codegen.export import export_controller
from symtdc.codegen.kernel import op_count
from symtdc.codegen.options import ExportOptions, default_measurement
from symtdc.codegen.replay import record, replay
from symtdc.codegen.toolchain import ArmToolchain, host_gcc, qemu_arm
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
    obj = compile_controller(
        export.c_sources, workdir / "obj", export.prefix, options.is_float, opt
    )
    rec = record(controller, rec_model, params, samples=samples, reference=reference)
    rep = replay(export, rec, workdir / "replay", opt)
    ins = rep.instructions()
    k = export.kernel
    return FootprintRow(
        controller=name,
        measurement=measurement,
        real=options.real,
        gains="baked" if options.bake_gains else "runtime",
        text=obj.sections[".text"],
        rodata=obj.sections[".rodata"],
        data=obj.sections[".data"],
        bss=obj.sections[".bss"],
        flash=obj.flash,
        ram=obj.ram,
        stack=obj.stack,
        stack_measured=int(rep.mcu.stack_bytes() or 0),
        stack_external=list(obj.external_calls),
        work_arg=k.sizes.arg,
        work_res=k.sizes.res,
        work_iw=k.sizes.iw,
        work_w=k.sizes.w,
        instructions_min=int(ins["min"]),
        instructions_mean=float(ins["mean"]),
        instructions_max=int(ins["max"]),
        replay_steps=rec.samples,
        replay_bit_exact=rep.identical,
        casadi_ops=k.ops.arithmetic,
        casadi_instructions=k.ops.instructions,
        step_ops=op_count(controller.step).arithmetic,
        double_symbols=double_symbols(obj.undefined),
        libm=sorted(s for s in obj.undefined if s not in ("memcpy", "memset")),
        robot=robot or "",
        n=controller.n,
    )


def check_tools() -> None:
    """Fail early, naming the Debian packages, if a tool of the report is missing."""
    ArmToolchain.find()
    qemu_arm()
    host_gcc()


def footprint_report(
    names: Sequence[str] | None = None,
    samples: int = 200,
    opt: tuple[str, ...] = flags.OPT,
    robot: str | None = None,
) -> list[FootprintRow]:
    """Measure every controller (the registry by default) in the four builds (for a
    robot of example-robot-data with ``robot``); one INFO line per build measured.

    Raises
    ------
    ParameterError
        When a name is given twice (it would be measured, and listed, twice).
    """
    twice = sorted({x for x in names or () if list(names or ()).count(x) > 1})
    if twice:
        raise ParameterError(f"--controllers: {', '.join(twice)} given twice; name each once")
    check_tools()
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
    "controller",
    "meas.",
    "real",
    "gains",
    ".text",
    ".rodata",
    ".data",
    ".bss",
    "flash",
    "stack static/measured",
    "work arg/res/iw/w",
    "instr/step min/mean/max",
    "CasADi ops kernel/step",
    "replay bit-exact",
    "double symbols",
)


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
