"""Items 2 and 3 of the suite: Monte Carlo throughput, and scaling against horizon
length, number of links and batch size."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.benchmark.common import fit_exponent, median_time


def batch_throughput(runs: int, cache: str) -> dict[str, float]:
    """Item 2: Monte Carlo runs of the 10 s velocity-free scenario, compile included."""
    from symtdc.experiment import Experiment
    from symtdc.sweep import run_sweep
    from symtdc.sweep.apply import nominal_values
    from symtdc.sweep.spec import monte_carlo_cases

    base = Experiment(controller="velocity-free", compiled=True)
    res = base.resolve()
    spec = {
        "runs": runs,
        "seed": 1,
        "parameters": {
            "m": {"scale": "uniform", "low": 0.7, "high": 1.3},
            "Fc": {"scale": "uniform", "low": 0.0, "high": 3.0},
            "payload": {"dist": "uniform", "low": 0.0, "high": 0.2},
        },
    }
    cases = monte_carlo_cases(
        spec, nominal_values(res.params, res.gains), res.gains.layout().names, 2
    )
    out: dict[str, float] = {}
    for backend in ("process", "thread"):
        fresh = tempfile.mkdtemp(prefix="symtdc-bench-")  # compile included
        t0 = time.perf_counter()
        r = run_sweep(
            base, cases, Path(fresh) / "sweep", backend=backend, cache=fresh, progress=False
        )
        wall = time.perf_counter() - t0
        out[f"{backend}_wall_s"] = wall
        out[f"{backend}_runs_per_s"] = runs / wall
        out[f"{backend}_diverged"] = r.diverged
    out["runs"] = runs
    return out


def horizon_scaling(lengths: list[float], cache: str, repeats: int) -> dict[str, Any]:
    """Item 3a: compiled horizon time against horizon length, with the fitted exponent.

    The loop is built and compiled once; each length evaluates its first N samples.
    """
    from symtdc.experiment import Experiment
    from symtdc.simulation.loop import build_closed_loop
    from symtdc.simulation.native import compile_horizon

    exp = Experiment(controller="velocity-free", time=max(lengths))
    ctrl, model, res = exp.build()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    K = res.settings.chunk
    fn = compile_horizon(loop.step, cache)[0]
    s0, p, theta = loop.initial_state(res.params), ctrl.p, res.params.pack()
    times = []
    for T in lengths:
        N = round(T / res.settings.h)
        U = loop.inputs(slice(0, N))

        def run(U: np.ndarray = U, N: int = N) -> None:
            st = s0
            for k in range(0, N, K):
                S, _ = fn(st, U[:, k : k + K], p, theta)
                st = np.asarray(S)[:, -1]

        times.append(median_time(run, repeats))
    return {"time_s": lengths, "run_s": times, "exponent": fit_exponent(lengths, times)}


def links_scaling(links: list[int], cache: str, repeats: int = 3) -> dict[str, Any]:
    """Item 3b: symbolic build time, step operations, compile time and compiled run time
    of a 1 s horizon against the number of links n (velocity-free on ``lagrange``)."""
    from symtdc.experiment import Experiment
    from symtdc.simulation.loop import build_closed_loop
    from symtdc.simulation.native import compile_horizon

    rows = []
    for n in links:
        exp = Experiment(controller="velocity-free", model="lagrange", links=n, time=1.0)
        t0 = time.perf_counter()
        ctrl, model, res = exp.build()
        loop = build_closed_loop(ctrl, model, res.reference, res.settings)
        build = time.perf_counter() - t0
        fresh = tempfile.mkdtemp(prefix="symtdc-bench-")
        fn, compiled = compile_horizon(loop.step, fresh)
        args = (loop.initial_state(res.params), loop.inputs(), ctrl.p, res.params.pack())
        run = median_time(lambda fn=fn, args=args: fn(*args), repeats)
        rows.append(
            {"n": n, "build_s": build, "step_ops": loop.step.n_instructions(),
             "compile_s": compiled.seconds, "run_1s_s": run}
        )  # fmt: skip
    ns = [r["n"] for r in rows]
    return {
        "rows": rows,
        "ops_exponent": fit_exponent(ns, [r["step_ops"] for r in rows]),
        "run_exponent": fit_exponent(ns, [r["run_1s_s"] for r in rows]),
    }


def batch_scaling(sizes: list[int], cache: str) -> dict[str, Any]:
    """Item 3c: sweep wall time against the number of runs (1 s runs, compiled)."""
    from symtdc.experiment import Experiment
    from symtdc.sweep import run_sweep
    from symtdc.sweep.spec import Case

    base = Experiment(controller="velocity-free", time=1.0, compiled=True)
    walls = []
    for B in sizes:
        cases = [Case(i, {"m": 0.5 + 0.1 * (i % 7) / 7}) for i in range(B)]
        d = tempfile.mkdtemp(prefix="symtdc-bench-")
        t0 = time.perf_counter()
        run_sweep(base, cases, Path(d) / "s", cache=cache, progress=False)
        walls.append(time.perf_counter() - t0)
    slope, intercept = np.polyfit(sizes, walls, 1)
    return {
        "runs": sizes,
        "wall_s": walls,
        "exponent": fit_exponent(sizes, walls),
        "exponent_top": fit_exponent(sizes[-3:], walls[-3:]),
        "per_run_s": float(slope),
        "fixed_s": float(intercept),
    }
