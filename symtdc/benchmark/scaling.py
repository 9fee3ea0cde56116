"""Items 2 and 3 of the suite: Monte Carlo throughput, and scaling against horizon
length, number of links and batch size."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.benchmark.common import cpu_children, fit_exponent, operations, wall_and_cpu


def _monte_carlo(runs: int) -> tuple[Any, list[Any]]:
    from symtdc.experiment import Experiment
    from symtdc.sweep.apply import nominal_values
    from symtdc.sweep.spec import monte_carlo_cases

    base = Experiment.from_fields(controller="velocity-free", compiled=True)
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
    names = res.gains.layout().names
    return base, monte_carlo_cases(spec, nominal_values(res.params, res.gains), names, 2)


def batch_throughput(runs: int, cache: str, exe: str | Path, rounds: int = 3) -> dict[str, Any]:
    """Item 2: ``runs`` Monte Carlo runs of the 10 s velocity-free scenario, compiled,
    warm cache, on the thread pool (``rounds`` times) and on the process pool (all
    cores), against the C reference: one C process running ``runs / 2`` (its CPU time per
    run, the C alone) and two C processes running ``runs / 2`` each at once (their wall
    time, and their CPU time per run: the C with both cores busy, as the sweep's two
    threads keep them). The C is measured before the first thread-pool sweep and after
    each; each sweep is paired with the mean of the C measured just before and just after
    it, and the ``*_paired`` ratios are the medians over the rounds (the machine's load
    changes between rounds, and falls on both sides of a pair alike)."""
    from symtdc.benchmark.reference import parallel_reference_runs, run_reference
    from symtdc.sweep import run_sweep

    base, cases = _monte_carlo(runs)
    warm = tempfile.mkdtemp(prefix="symtdc-bench-")
    run_sweep(base, cases[:2], Path(warm) / "warm", cache=cache, progress=False)  # compiles
    out: dict[str, Any] = {"runs": runs, "workers": os.cpu_count(), "rounds": rounds}
    half = max(runs // 2, 1)
    c_cpu: list[float] = []
    c_two: list[dict[str, float]] = []

    def measure_c() -> None:
        c_cpu.append(run_reference(exe, "velocity-free", runs=half)["total_cpu_s"] / half)
        c_two.append(parallel_reference_runs(exe, "velocity-free", 2, half))

    def sweep(backend: str) -> tuple[float, float, int]:
        d = tempfile.mkdtemp(prefix="symtdc-bench-")
        c0, t0 = cpu_children(also_self=True), time.perf_counter()
        r = run_sweep(base, cases, Path(d) / "s", backend=backend, cache=cache, progress=False)
        return time.perf_counter() - t0, cpu_children(also_self=True) - c0, r.diverged

    measure_c()
    walls, cpus = [], []
    for _ in range(rounds):
        wall, cpu, out["thread_diverged"] = sweep("thread")
        walls.append(wall)
        cpus.append(cpu / runs)
        measure_c()  # the C again, right after: the load of both halves

    def paired(xs: list[float], c: list[float]) -> float:
        """Median over the rounds of x_j against the mean of the C before and after it."""
        return float(np.median([x / ((c[j] + c[j + 1]) / 2) for j, x in enumerate(xs)]))

    busy = [c["cpu_per_run_s"] for c in c_two]
    two_wall = [c["wall_s"] for c in c_two]
    out["thread_cpu_to_c_busy_paired"] = paired(cpus, busy)
    out["thread_cpu_to_c_alone_paired"] = paired(cpus, c_cpu)
    out["thread_wall_to_limit_paired"] = paired(walls, [1.3 * w + 0.5 for w in two_wall])
    out["thread_wall_s"] = float(np.median(walls))
    out["thread_cpu_per_run_s"] = float(np.median(cpus))
    out["thread_cpu_s"] = out["thread_cpu_per_run_s"] * runs
    out["thread_rounds"] = {"wall_s": walls, "cpu_per_run_s": cpus}
    out["process_wall_s"], out["process_cpu_s"], out["process_diverged"] = sweep("process")
    out["c_cpu_per_run_s"] = float(np.median(c_cpu))
    out["c_two_processes_wall_s"] = float(np.median(two_wall))
    out["c_two_processes_cpu_per_run_s"] = float(np.median(busy))
    out["c_measurements"] = {
        "cpu_per_run_s": c_cpu,
        "two_processes_wall_s": two_wall,
        "two_processes_cpu_per_run_s": busy,
    }
    return out


def horizon_scaling(lengths: list[float], cache: str, repeats: int) -> dict[str, Any]:
    """Item 3a: compiled run time (the C loop alone) against horizon length, with the
    fitted exponent. The loop is built and compiled once; each length runs its first N
    samples."""
    from symtdc.experiment import Experiment
    from symtdc.simulation.loop import build_closed_loop
    from symtdc.simulation.result import initial
    from symtdc.simulation.run import native_loop

    exp = Experiment.from_fields(controller="velocity-free", time=max(lengths), compiled=True)
    ctrl, model, res = exp.build()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    native = native_loop(loop, cache)
    s0, p, theta = loop.initial_state(res.params), ctrl.p.copy(), res.params.pack()
    lim = np.array([res.settings.divergence_limit])
    times = []
    for T in lengths:
        N = round(T / res.settings.h)
        U = np.asfortranarray(loop.inputs(slice(0, N)))

        def run(U: np.ndarray = U) -> None:
            native.run(s0.copy(), U, p, theta, lim, initial(ctrl.n))

        times.append(wall_and_cpu(run, repeats)[1])
    return {"time_s": lengths, "run_cpu_s": times, "exponent": fit_exponent(lengths, times)}


#: per-joint gains of conventional TDC that keep every n-link arm bounded (the default
#: for n != 2, docs/choices.md), so each n runs its whole 10 s
LINK_GAINS = {"Mbar": 0.05, "KD": 80.0, "KP": 200.0}


def links_scaling(links: list[int], cache: str, repeats: int = 3) -> dict[str, Any]:
    """Item 3b: against the number of links n of the ``lagrange`` arm (conventional TDC
    with :data:`LINK_GAINS`): symbolic build time, step operations, cold compile time
    (wall, and the compiler's CPU time) and the CPU time of a compiled 10 s
    ``simulate`` (every n in alternation, ``repeats`` rounds); and the operations of the
    same loop on the printed model at n = 2."""
    from symtdc.errors import DivergenceError
    from symtdc.experiment import Experiment
    from symtdc.simulation import simulate
    from symtdc.simulation.compiled import compile_loop
    from symtdc.simulation.loop import build_closed_loop, observed_step

    def experiment(model: str, n: int) -> Any:
        sets = {k: (v,) * n for k, v in LINK_GAINS.items()}
        return Experiment.from_fields(
            controller="tdc", model=model, links=n, sets=sets, compiled=True
        )

    rows: list[dict[str, Any]] = []
    runs: list[Any] = []
    for n in links:
        t0 = time.perf_counter()
        ctrl, model, res = experiment("lagrange", n).build()
        loop = build_closed_loop(ctrl, model, res.reference, res.settings)
        observed = observed_step(loop)
        build = time.perf_counter() - t0
        fresh = tempfile.mkdtemp(prefix="symtdc-bench-")
        k0, t0 = cpu_children(), time.perf_counter()
        compile_loop(observed, fresh)
        compile_s, compile_cpu = time.perf_counter() - t0, cpu_children() - k0

        def run(ctrl: Any = ctrl, model: Any = model, res: Any = res, fresh: str = fresh) -> bool:
            """Whether it diverged (timed all the same; reported below)."""
            try:
                simulate(ctrl, model, res.params, res.settings, res.reference, cache=fresh)
            except DivergenceError:
                return True
            return False

        diverged = run()
        runs.append(run)
        rows.append(
            {"n": n, "build_s": build, "step_ops": operations(loop.step),
             "compile_s": compile_s, "compile_cpu_s": compile_cpu, "diverged": diverged}
        )  # fmt: skip
    # the 10 s runs of every n in alternation, so the machine's load falls on all alike
    times: list[list[tuple[float, float]]] = [[] for _ in rows]
    for _ in range(repeats):
        for j, run in enumerate(runs):
            times[j].append(wall_and_cpu(run, 1))
    for row, t in zip(rows, times, strict=True):
        row["run_10s_s"] = float(np.median([w for w, _ in t]))
        row["run_10s_cpu_s"] = float(np.median([c for _, c in t]))
        row["run_10s_cpu_each_s"] = [c for _, c in t]
    ctrl, model, res = experiment("printed", 2).build()
    printed_ops = operations(build_closed_loop(ctrl, model, res.reference, res.settings).step)
    ns = [r["n"] for r in rows]
    ran = [r for r in rows if not r["diverged"]]  # a diverged run stopped early
    return {
        "rows": rows,
        "printed_step_ops": printed_ops,
        "ops_exponent": fit_exponent(ns, [r["step_ops"] for r in rows]),
        "run_exponent": fit_exponent([r["n"] for r in ran], [r["run_10s_cpu_s"] for r in ran])
        if len(ran) > 1
        else float("nan"),
    }


def batch_scaling(sizes: list[int], cache: str) -> dict[str, Any]:
    """Item 3c: sweep wall time against the number of runs (1 s runs, compiled)."""
    from symtdc.experiment import Experiment
    from symtdc.sweep import run_sweep
    from symtdc.sweep.spec import Case

    base = Experiment.from_fields(controller="velocity-free", time=1.0, compiled=True)
    walls = []
    for B in sizes:
        cases = [Case(i, {"m": 0.5 + 0.1 * (i % 7) / 7}) for i in range(B)]
        d = tempfile.mkdtemp(prefix="symtdc-bench-")
        t0 = time.perf_counter()
        run_sweep(base, cases, Path(d) / "s", cache=cache, progress=False)  # auto: thread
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
