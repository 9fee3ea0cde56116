"""Symbolic build cost of the Euler–Lagrange arm against the number of links.

For n = 2 ... 12: time to derive the model, operation count of the forward dynamics
Function (LDL^T solve, no symbolic inverse) and of M, and the median time of one fd
evaluation in CasADi's virtual machine.

    python -m symtdc.benchmark.models [--max-links 12]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from symtdc.benchmark.common import wall_and_cpu
from symtdc.models import build_model
from symtdc.params import ArmParams


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--max-links", type=int, default=12)
    args = ap.parse_args()
    print(f"{'n':>3}{'build (s)':>12}{'fd ops':>10}{'M ops':>9}{'fd eval (us)':>14}")
    for n in range(2, args.max_links + 1):
        t0 = time.perf_counter()
        m = build_model("lagrange", n)
        build = time.perf_counter() - t0
        th = ArmParams.default(n).pack()
        rng = np.random.default_rng(n)
        q, dq, tau = rng.uniform(-1, 1, (3, n))
        fd_s = wall_and_cpu(lambda m=m, q=q, dq=dq, tau=tau, th=th: m.fd(q, dq, tau, th), 200)[0]
        print(
            f"{n:>3}{build:12.3f}{m.fd.n_instructions():10d}{m.M.n_instructions():9d}"
            f"{1e6 * fd_s:14.1f}"
        )


if __name__ == "__main__":
    main()
