"""Item 1 of the suite: the paper's 10 s scenario, every way it can be run, against the
hand-written C reference measured in the same run.

For one controller (``tdc`` or ``velocity-free``), wall and CPU time (medians) of:

* ``c``: the hand-written C loop (:mod:`symtdc.benchmark.reference`), per run, timed
  inside the C program;
* ``plain_python``: the same loop in plain Python ``math``, the baseline a user writes;
* ``casadi_loop``: a per-sample Python loop calling the controller, plant and reference
  Functions;
* ``vm``: :func:`~symtdc.simulation.simulate` in CasADi's virtual machine, called again
  with the same structure;
* ``simulate``: ``simulate`` with ``compiled``, called again with the same structure
  (the built step and the loaded library are reused; the whole call is timed);
* ``kernel``: the compiled C loop alone over the horizon (no Python around it);
* ``compile``: building and compiling the compiled loop from a cold cache.

The C reference and ``simulate`` are measured in alternation, so the load of a shared
machine falls on both alike; ``simulate_to_c_cpu_paired`` is the median of the ratios of
each ``simulate`` to the C measured just before it.
"""

from __future__ import annotations

import tempfile
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.benchmark.common import cpu_children, operations, wall_and_cpu
from symtdc.benchmark.reference import plain_python_run, run_reference
from symtdc.layout import plant_layout, read_sensors


def _casadi_loop(ctrl: Any, model: Any, res: Any, loop: Any) -> Any:
    """The per-sample loop over the controller's, the plant's and the reference's
    Functions (each call converts its inputs)."""
    from symtdc.simulation.plant import plant_step

    s = res.settings
    plant = plant_step(model, s.h, s.integrator)
    theta, p, N = res.params.pack(), ctrl.p, s.samples
    st = loop.state.unpack(loop.initial_state(res.params))
    ts = np.arange(N) * s.h
    xq, xdq = (plant_layout(ctrl.n).slice(f) for f in ("q", "dq"))
    reads = read_sensors(ctrl.y_layout, {f: f for f in loop.state.names})

    def run() -> None:
        x, a, z = np.concatenate([st["q"], st["dq"]]), st["a_prev"], st["z"]
        for k in range(N):
            r = np.concatenate([np.asarray(v).ravel() for v in res.reference.fn(ts[k])])
            now = {"q": x[xq], "dq": x[xdq], "a_prev": a}
            y = np.concatenate([now[f] for f in reads])
            tau, z = ctrl.step(z, y, r, p)
            xn, an = plant(x, tau, theta)
            x, a = np.asarray(xn).ravel(), np.asarray(an).ravel()

    return run


def paper_scenario(controller: str, repeats: int, cache: str, exe: str | Path) -> dict[str, Any]:
    """The timings of the module docstring for ``controller``; each ``*_s`` a median wall
    time, each ``*_cpu_s`` a median CPU time, per 10 s run."""
    import dataclasses

    from symtdc.experiment import Experiment
    from symtdc.simulation import simulate
    from symtdc.simulation.compiled import compile_loop
    from symtdc.simulation.loop import observed_step
    from symtdc.simulation.result import initial
    from symtdc.simulation.run import native_loop

    exp = Experiment(controller=controller)
    ctrl, model, res = exp.build()
    vm_settings = res.settings
    c_settings = dataclasses.replace(vm_settings, compiled=True)

    run = partial(simulate, ctrl, model, res.params)
    run_compiled = partial(run, c_settings, res.reference, cache=cache)
    run_vm = partial(run, vm_settings, res.reference)

    # cold compile of the compiled loop, wall and the compiler's CPU time
    from symtdc.simulation.loop import build_closed_loop

    t0 = time.perf_counter()
    loop = build_closed_loop(ctrl, model, res.reference, c_settings)
    build_s = time.perf_counter() - t0
    fresh = tempfile.mkdtemp(prefix="symtdc-bench-")
    c0, t0 = cpu_children(), time.perf_counter()
    compile_loop(observed_step(loop), fresh)
    compile_s, compile_cpu_s = time.perf_counter() - t0, cpu_children() - c0

    run_compiled()  # warm: builds nothing more, loads the library once
    c_wall, c_cpu, s_wall, s_cpu = [], [], [], []
    # alternate, so the machine's load falls on both; each side the median of three runs
    # (the C's inside its process), so one run slowed by the machine counts on neither
    for _ in range(3 * repeats):
        c = run_reference(exe, controller, runs=3)
        c_wall.append(c["median_s"])
        c_cpu.append(c["median_cpu_s"])
        w, u = wall_and_cpu(run_compiled, 3)
        s_wall.append(w)
        s_cpu.append(u)
    native = native_loop(loop, cache)
    s0 = loop.initial_state(res.params)
    U = np.asfortranarray(loop.inputs())
    p, th, lim = ctrl.p.copy(), res.params.pack(), np.array([vm_settings.divergence_limit])

    def kernel() -> None:
        native.run(s0.copy(), U, p, th, lim, initial(ctrl.n))

    run_vm()
    out: dict[str, Any] = {
        "c_s": float(np.median(c_wall)),
        "c_cpu_s": float(np.median(c_cpu)),
        "simulate_s": float(np.median(s_wall)),
        "simulate_cpu_s": float(np.median(s_cpu)),
        # each simulate() against the C measured just before it: the pair shares the load
        "simulate_to_c_cpu_paired": float(np.median(np.divide(s_cpu, c_cpu))),
        "simulate_to_c_paired": float(np.median(np.divide(s_wall, c_wall))),
        "build_s": build_s,
        "compile_s": compile_s,
        "compile_cpu_s": compile_cpu_s,
        "step_ops": operations(loop.step),
    }
    for key, fn, reps in (
        ("kernel", kernel, repeats),
        ("vm", run_vm, repeats),
        ("plain_python", lambda: plain_python_run(controller), max(1, repeats // 2)),
        ("casadi_loop", _casadi_loop(ctrl, model, res, loop), max(1, repeats // 3)),
    ):
        out[f"{key}_s"], out[f"{key}_cpu_s"] = wall_and_cpu(fn, reps)
    return out


def ratios(r: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Each timing of :func:`paper_scenario` against the C reference, the plain-Python
    loop and the VM, in wall and in CPU time."""
    out: dict[str, dict[str, float]] = {}
    for key in ("simulate", "kernel", "vm", "plain_python", "casadi_loop"):
        out[key] = {
            "to_c": r[f"{key}_s"] / r["c_s"],
            "to_c_cpu": r[f"{key}_cpu_s"] / r["c_cpu_s"],
            "to_plain_python": r[f"{key}_s"] / r["plain_python_s"],
            "to_vm": r[f"{key}_s"] / r["vm_s"],
        }
    return out
