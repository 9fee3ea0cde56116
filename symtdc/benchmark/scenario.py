"""Item 1 of the suite: the paper's 10 s scenario, as a per-sample Python loop, in
CasADi's VM and compiled."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from typing import Any

import numpy as np

from symtdc.benchmark.common import median_time
from symtdc.signals import plant_layout, read_sensors


def paper_scenario(controller: str, repeats: int, cache: str) -> dict[str, float]:
    """(a), (b), (c) of item 1 for one controller; (c) is what ``--compiled`` runs (the
    step in our C loop), and the compiled ``mapaccum`` is reported beside it."""
    from symtdc.experiment import Experiment
    from symtdc.simulation import simulate
    from symtdc.simulation.compiled import compile_function
    from symtdc.simulation.loop import build_closed_loop
    from symtdc.simulation.native import compile_horizon
    from symtdc.simulation.plant import plant_step

    exp = Experiment(controller=controller)
    ctrl, model, res = exp.build()
    s = res.settings
    loop = build_closed_loop(ctrl, model, res.reference, s)
    plant = plant_step(model, s.h, s.integrator)
    theta, p, N = res.params.pack(), ctrl.p, s.samples
    s0 = loop.initial_state(res.params)
    ts = np.arange(N) * s.h
    st = loop.state.unpack(s0)
    xq, xdq = (plant_layout(ctrl.n).slice(f) for f in ("q", "dq"))
    # the state field each block of y reads (the sensor table), in y order
    reads = read_sensors(ctrl.y_layout, {f: f for f in loop.state.names})

    def python_loop() -> None:
        x, a, z = np.concatenate([st["q"], st["dq"]]), st["a_prev"], st["z"]
        for k in range(N):
            r = np.concatenate([np.asarray(v).ravel() for v in res.reference.fn(ts[k])])
            now = {"q": x[xq], "dq": x[xdq], "a_prev": a}
            y = np.concatenate([now[f] for f in reads])
            tau, z = ctrl.step(z, y, r, p)
            xn, an = plant(x, tau, theta)
            x, a = np.asarray(xn).ravel(), np.asarray(an).ravel()

    K = min(s.chunk, N)
    U = loop.inputs()

    def horizon(fn: Any) -> Callable[[], None]:
        def run() -> None:
            st = s0
            for k in range(0, N, K):
                S, _ = fn(st, U[:, k : k + K], p, theta)
                st = np.asarray(S)[:, -1]

        return run

    t_loop = median_time(python_loop, max(1, repeats // 2))
    vm = loop.chunk_function(K)
    t_vm = median_time(horizon(vm), repeats)
    fresh = tempfile.mkdtemp(prefix="symtdc-bench-")  # compile time measured from cold
    native, compiled = compile_horizon(loop.step, fresh)
    t_c = median_time(horizon(native), repeats)
    jitted = compile_function(loop.step.mapaccum("chunk", K), fresh)
    t_m = median_time(horizon(jitted.function), repeats)
    t_sim = median_time(lambda: simulate(ctrl, model, res.params, s, res.reference), repeats)
    return {
        "python_loop_s": t_loop,
        "vm_s": t_vm,
        "compiled_s": t_c,
        "compile_s": compiled.seconds,
        "vm_speedup": t_loop / t_vm,
        "compiled_speedup": t_loop / t_c,
        "compiled_mapaccum_s": t_m,
        "simulate_s": t_sim,
        "step_ops": loop.step.n_instructions(),
    }
