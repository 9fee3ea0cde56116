"""Quick start: conventional TDC, eq. (6), on the paper's arm, from Python.

    python examples/quickstart.py [OUT_DIR]

Writes tdc.png, tdc.csv and tdc.json to OUT_DIR (default ./out) and prints Table 1-style
error ranges. The same run from the shell: ``symtdc simulate --plot out/tdc.png``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from symtdc.controllers import TDCGains, build_tdc
from symtdc.errors import DivergenceError
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.simulation import SimSettings, simulate


def main(out: Path) -> None:
    arm = ArmParams.paper()
    controller = build_tdc(gains=TDCGains.paper(), measurement="ideal")
    result = simulate(controller, build_model("printed"), arm, SimSettings(time=10.0))
    result.plot(out / "tdc.png")
    result.to_csv(out / "tdc.csv")
    result.to_json(out / "tdc.json")
    for i, (lo, hi) in enumerate(
        zip(result.metrics["e_abs_min"], result.metrics["e_abs_max"], strict=True)
    ):
        print(f"e_r{i + 1} = {lo:.4g} ~ {hi:.4g} rad")
    # the same gains on the physically consistent arm violate Lemma 2 and diverge
    try:
        simulate(controller, build_model("lagrange"), arm)
    except DivergenceError as exc:
        print(f"lagrange: diverged at t = {exc.time:g} s, {exc.result.t.size} samples kept")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
