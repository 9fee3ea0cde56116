"""How long one ``RealtimeController.step`` takes from Python, against a CasADi call.

For the paper's arm and the Panda, tdc and velocity-free (each with codegen's default
measurement; a quick run the paper's arm only): the time of one ``step(y, r)`` called
from a Python loop, and of one call of the controller's CasADi step Function
``step(z, y, r, p)`` with numpy arrays, measured in the same run, in CPU time and wall
time (medians of ``repeats`` rounds); and the ctypes backend's step, for the record of
why the extension is the default. Part of
``symtdc bench`` (the targets in docs/performance.md); alone::

    python -m symtdc.realtime.bench [--repeats 5] [--json out/realtime.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.benchmark.common import wall_and_cpu
from symtdc.codegen.options import default_measurement
from symtdc.experiment import Experiment
from symtdc.realtime.controller import RealtimeController

#: (label, robot or None, controller, limit of one step in µs): the issue's targets
CASES: tuple[tuple[str, str | None, str, float], ...] = (
    ("paper arm", None, "tdc", 2.0),
    ("paper arm", None, "velocity-free", 2.0),
    ("panda", "panda", "tdc", 4.0),
    ("panda", "panda", "velocity-free", 4.0),
)
#: at most this fraction of a CasADi call measured in the same run
CASADI_FRACTION = 1.0 / 20.0
#: steps between resets (the state stays bounded for the constant inputs used)
CHUNK = 1000


def _step_loop(ctrl: RealtimeController, chunks: int) -> Callable[[], None]:
    """``chunks`` x :data:`CHUNK` steps from a Python loop, reset between chunks."""
    rng = np.random.default_rng(0)
    y = rng.uniform(-0.1, 0.1, ctrl.y_layout.size)
    r = rng.uniform(-0.1, 0.1, ctrl.r_layout.size)
    step, reset = ctrl.step, ctrl.reset

    def loop() -> None:
        for _ in range(chunks):
            reset()
            for _ in range(CHUNK):
                step(y, r)

    return loop


def measure(
    robot: str | None,
    controller: str,
    repeats: int,
    cache: str | Path | None,
    quick: bool,
    ctypes_too: bool = True,
) -> dict[str, Any]:
    """Time one controller's ``step`` (and with ``ctypes_too`` the ctypes backend's) and
    its CasADi Function: medians over ``repeats`` rounds, per call."""
    measurement = default_measurement(controller)
    exp = Experiment(controller=controller, measurement=measurement, robot=robot)
    t0 = time.perf_counter()
    ctrl = RealtimeController.from_experiment(exp, cache=cache)
    build_s = time.perf_counter() - t0
    chunks = 20 if quick else 100
    rt_loop = _step_loop(ctrl, chunks)
    rng = np.random.default_rng(0)
    y = rng.uniform(-0.1, 0.1, ctrl.y_layout.size)
    r = rng.uniform(-0.1, 0.1, ctrl.r_layout.size)
    f, z, p = ctrl.controller.step, ctrl.z0.astype(float), ctrl.controller.p
    casadi_calls = 200 if quick else 1000

    def casadi_loop() -> None:
        for _ in range(casadi_calls):
            f(z, y, r, p)

    rt_loop()  # warm: caches, branch predictors, the first page faults
    casadi_loop()
    calls = chunks * CHUNK
    rt_wall, rt_cpu = (x / calls for x in wall_and_cpu(rt_loop, repeats))
    ca_wall, ca_cpu = (x / casadi_calls for x in wall_and_cpu(casadi_loop, repeats))
    extra: dict[str, Any] = {}
    if ctypes_too and ctrl.backend != "ctypes":
        ct = RealtimeController(ctrl.controller, ctrl.options, backend="ctypes", cache=cache)
        ct_loop = _step_loop(ct, chunks)
        ct_loop()
        extra["ctypes_step_s"], extra["ctypes_step_cpu_s"] = (
            x / calls for x in wall_and_cpu(ct_loop, repeats)
        )
    return {
        "robot": robot or "paper arm",
        "controller": controller,
        "n": ctrl.n,
        "backend": ctrl.backend,
        "y": list(ctrl.y_layout.names),
        "build_s": build_s,
        "cache_hit": ctrl.loaded.cache_hit,
        "step_s": rt_wall,
        "step_cpu_s": rt_cpu,
        "casadi_s": ca_wall,
        "casadi_cpu_s": ca_cpu,
        "to_casadi_cpu": rt_cpu / ca_cpu,
        "calls": calls,
        "casadi_calls": casadi_calls,
        **extra,
    }


def realtime_bench(
    cache: str | Path | None, repeats: int, quick: bool, log: Callable[[str], None] = print
) -> dict[str, Any]:
    """Every case of :data:`CASES`: the ``"realtime"`` item of ``symtdc bench``."""
    rows = []
    for i, (label, robot, controller, limit) in enumerate(CASES):
        if quick and robot is not None:
            continue  # a quick run times the paper's arm only
        row = measure(robot, controller, repeats, cache, quick, ctypes_too=not quick or i == 0)
        row["label"], row["limit_s"] = label, limit * 1e-6
        rows.append(row)
        log(
            f"RealtimeController.step, {label}, {controller} ({row['backend']}): "
            f"{row['step_cpu_s'] * 1e6:.2f} µs CPU ({row['step_s'] * 1e6:.2f} µs wall); "
            f"CasADi call {row['casadi_cpu_s'] * 1e6:.1f} µs CPU: "
            f"1/{1 / row['to_casadi_cpu']:.0f} of it"
            + (
                f"; through ctypes {row['ctypes_step_cpu_s'] * 1e6:.2f} µs CPU"
                if "ctypes_step_cpu_s" in row
                else ""
            )
        )
    return {"rows": rows, "casadi_fraction": CASADI_FRACTION}


def main(argv: list[str] | None = None) -> int:
    """``python -m symtdc.realtime.bench``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed rounds (medians)")
    ap.add_argument("--quick", action="store_true", help="fewer calls per round")
    ap.add_argument("--cache-dir", default=None, help="cache of compiled code (default: fresh)")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers as JSON")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats: expected a positive integer, got {args.repeats}")
    cache = args.cache_dir or tempfile.mkdtemp(prefix="symtdc-rt-bench-")
    data = realtime_bench(cache, args.repeats, args.quick)
    from symtdc.benchmark.targets import render_targets, targets

    print(render_targets(targets({"realtime": data})), end="")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(data, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
