"""Solve times of the Lemma 1 check and the gain design against the number of joints.

For n = 2 ... 50: the design (L1, L2 by Y = P L under conditions 1-4 and the sampled-data
condition 5 at h = 1 ms, then Newton on k1) at T = 10 I with C̄ = 1, and the check of the
designed gains (all five conditions), each as wall time (cvxpy compilation
included) and as the time the solver reports. The check's per-joint LMIs are also timed
against the one full 4n × 4n LMI, and both against the paper's four conditions alone
(the ratios are the cost of condition 5, measured in the same run).

    python -m symtdc.lmi.benchmark [--max-n 50] [--step 1] [--solver CLARABEL]
"""

from __future__ import annotations

import argparse
import time

from symtdc.controllers import ObserverGains
from symtdc.lmi import DesignSpec, Sampling, check_lemma1, design_gains


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--max-n", type=int, default=50)
    ap.add_argument("--step", type=int, default=1)
    ap.add_argument("--solver", default="CLARABEL")
    ap.add_argument("--full-up-to", type=int, default=20, help="time the full LMI up to this n")
    args = ap.parse_args()
    print(
        f"{'n':>3} {'check wall':>11} {'check solver':>13} {'full wall':>10} {'full solver':>12} "
        f"{'design wall':>12} {'design solver':>14} {'solves':>7} {'holds':>6} "
        f"{'4-cond check':>13} {'4-cond design':>14} {'ratio check':>12} {'ratio design':>13}"
    )
    print(
        f"{'':>3} {'(ms)':>11} {'(ms)':>13} {'(ms)':>10} {'(ms)':>12} {'(ms)':>12} {'(ms)':>14}"
        f" {'':>7} {'':>6} {'wall (ms)':>13} {'wall (ms)':>14}"
    )
    for n in range(2, args.max_n + 1, args.step):
        base = ObserverGains.default(n)
        t0 = time.perf_counter()
        res = design_gains(base, DesignSpec(lipschitz=1.0, eta_min=0.01), T=(10.0,) * n,
                           solver=args.solver)  # fmt: skip
        d_wall = time.perf_counter() - t0
        if res.gains is None:
            raise RuntimeError(f"design failed at n = {n}: {res.reason}")
        t0 = time.perf_counter()
        rep = check_lemma1(res.gains, 1.0, solver=args.solver, sampling=Sampling())
        c_wall = time.perf_counter() - t0
        c_solver = sum(s.solve_time for s in rep.solves)
        full = full_s = "-"
        if n <= args.full_up_to:
            t0 = time.perf_counter()
            rep_f = check_lemma1(res.gains, 1.0, solver=args.solver, form="full")
            full = f"{1e3 * (time.perf_counter() - t0):.1f}"
            full_s = f"{1e3 * sum(s.solve_time for s in rep_f.solves):.2f}"
        # the paper's four conditions only, in the same run: the cost of condition 5
        t0 = time.perf_counter()
        res4 = design_gains(base, DesignSpec(lipschitz=1.0, eta_min=0.01, h=None),
                            T=(10.0,) * n, solver=args.solver)  # fmt: skip
        d4 = time.perf_counter() - t0
        t0 = time.perf_counter()
        check_lemma1(res.gains, 1.0, solver=args.solver)
        c4 = time.perf_counter() - t0
        assert res4.gains is not None, res4.reason
        print(
            f"{n:>3} {1e3 * c_wall:>11.1f} {1e3 * c_solver:>13.2f} {full:>10} {full_s:>12} "
            f"{1e3 * d_wall:>12.1f} {1e3 * res.solve_time:>14.2f} {res.solves:>7} "
            f"{'yes' if rep.holds else 'no':>6} {1e3 * c4:>13.1f} {1e3 * d4:>14.1f} "
            f"{c_wall / c4:>12.2f} {d_wall / d4:>13.2f}"
        )


if __name__ == "__main__":
    main()
