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
from pathlib import Path

from symtdc.codegen.export import export_controller
from symtdc.codegen.footprint import footprint_report, to_json, to_markdown
from symtdc.codegen.options import ExportOptions, default_measurement
from symtdc.codegen.pil import PIL_ATOL, PIL_RTOL, PilSettings, run_pil
from symtdc.controllers import CONTROLLER_NAMES, build_controller
from symtdc.models import build_model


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
