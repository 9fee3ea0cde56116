"""Time a 10 s paper run of conventional TDC on eq. (48) as printed, three ways.

1. a per-sample Python loop that calls the controller's step and the plant's interval
   Function (10 000 times each);
2. the whole horizon as one ``mapaccum`` Function, interpreted by CasADi's VM;
3. the same horizon JIT-compiled by CasADi with gcc -O2.

Medians over repeats, measured in one run, with ratios to the Python loop. The machine is
shared, so only the ratios are meant to be compared between runs.

    python benchmarks/bench_horizon.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from symtdc.controllers import build_tdc
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation import SimSettings, build_closed_loop


def _median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats per variant")
    args = ap.parse_args()

    params = ArmParams.paper()
    theta = params.pack()
    ctrl = build_tdc()
    settings = SimSettings(time=10.0)
    loop = build_closed_loop(ctrl, build_model("printed"), Reference.sine(2), settings)
    s0, U = loop.initial_state(params), loop.inputs()
    n, N = ctrl.n, settings.samples
    from symtdc.simulation.plant import plant_step

    plant = plant_step(loop.model, settings.h, settings.integrator)
    ref = loop.reference.fn

    def python_loop() -> np.ndarray:
        x, a, z = s0[: 2 * n], s0[2 * n : 3 * n], s0[3 * n :]
        for k in range(N):
            r = np.concatenate([np.asarray(v).ravel() for v in ref(U[0, k])])
            y = np.concatenate([x[:n], x[n:], a])
            tau, z = ctrl.step(z, y, r, ctrl.p)
            xn, an = plant(x, tau, theta)
            x, a = np.asarray(xn).ravel(), np.asarray(an).ravel()
        return x

    t0 = time.perf_counter()
    H = loop.horizon(jit=False)
    build_vm = time.perf_counter() - t0
    t0 = time.perf_counter()
    Hj = loop.horizon(jit=True)
    build_jit = time.perf_counter() - t0

    def run(h):
        return lambda: np.asarray(h(s0, U, ctrl.p, theta)[0])[: 2 * n, -1]

    t_loop, x_loop = _median_time(python_loop, max(1, args.repeats // 2))
    t_vm, x_vm = _median_time(run(H), args.repeats)
    t_jit, x_jit = _median_time(run(Hj), args.repeats)
    agree = max(np.abs(x_vm - x_loop).max(), np.abs(x_jit - x_vm).max())

    print(
        f"10 s paper run, conventional TDC on 'printed', N = {N} samples, "
        f"rk4 x {settings.integrator.substeps}"
    )
    print(f"{'variant':<34}{'median (s)':>12}{'speed-up':>10}")
    for name, t in (
        ("python loop (step + plant calls)", t_loop),
        ("mapaccum horizon (VM)", t_vm),
        ("mapaccum horizon (JIT, gcc -O2)", t_jit),
    ):
        print(f"{name:<34}{t:12.4f}{t_loop / t:10.1f}x")
    print(
        f"JIT over VM: {t_vm / t_jit:.1f}x;  build: horizon {build_vm:.3f} s, "
        f"JIT compile {build_jit:.2f} s"
    )
    print(f"final states agree to {agree:.1e} (max abs difference)")


if __name__ == "__main__":
    main()
