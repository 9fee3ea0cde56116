"""The yardsticks of the suite: the hand-written C loop and a plain-Python ``math`` loop.

Both are the paper's 10 s closed loop (conventional TDC or the velocity-free control,
eq. (48) as printed, RK4 x 4 at h = 1 ms, ideal measurement, the paper's arm and gains),
written without CasADi:

* ``reference_loop.c`` beside this module, compiled by gcc -O3 (the flags of
  ``--compiled``): what a C programmer would write by hand. Every timing of
  ``symtdc bench`` is reported as a ratio to it, measured in the same run.
* :func:`plain_python_run`: the same loop in Python floats and :mod:`math`, the baseline
  a Python user would write.

tests/test_benchmark_reference.py checks both against :func:`symtdc.simulation.simulate`.
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path
from typing import Any

from symtdc.simulation.compiled import CompilerError
from symtdc.toolchain import find_tool

SOURCE = Path(__file__).with_name("reference_loop.c")
#: the controllers reference_loop.c implements: the paper scenario of `symtdc bench`
CONTROLLERS: tuple[str, ...] = ("tdc", "velocity-free")
FLAGS: tuple[str, ...] = ("-O3",)


def build_reference(outdir: str | Path, compiler: str = "gcc") -> Path:
    """Compile ``reference_loop.c`` into ``outdir``; the executable's path."""
    exe = Path(outdir) / "reference_loop"
    exe.parent.mkdir(parents=True, exist_ok=True)
    cc = find_tool(compiler)
    cmd = [cc, *FLAGS, "-std=c99", "-Wall", "-Wextra", "-o", str(exe), str(SOURCE), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise CompilerError(f"{' '.join(cmd)} failed:\n{res.stderr[-2000:]}")
    return exe


def run_reference(exe: str | Path, controller: str, runs: int = 1, seconds: float = 10.0) -> dict:
    """Run ``runs`` closed loops of ``seconds`` in one process; the C program's JSON
    (metrics of the last run, ``median_s``, ``min_s``, ``total_s`` per run, timed in C)."""
    out = subprocess.run(
        [str(exe), controller, str(runs), repr(seconds)], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def parallel_reference_runs(
    exe: str | Path, controller: str, processes: int, runs_each: int, seconds: float = 10.0
) -> dict[str, float]:
    """``processes`` C processes started together, ``runs_each`` runs each: ``wall_s``,
    the wall time until the last one exits, and ``cpu_per_run_s``, their CPU time per
    run (timed in C): the C's cost per run with every core busy, as in a sweep on a
    thread pool of as many workers."""
    cmd = [str(exe), controller, str(runs_each), repr(seconds)]
    t0 = time.perf_counter()
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(processes)]
    outs = [p.communicate()[0] for p in procs]
    wall = time.perf_counter() - t0
    for p in procs:
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited with {p.returncode}")
    cpu = sum(json.loads(o)["total_cpu_s"] for o in outs)
    return {"wall_s": wall, "cpu_per_run_s": cpu / (processes * runs_each)}


# --- the plain-Python loop: the same arithmetic as reference_loop.c ---------------------

_ARM = {"m1": 0.5, "m2": 0.5, "l1": 1.0, "l2": 0.8, "g": 9.8, "Fc": (0.02, 0.02)}
H, SUBSTEPS, LIMIT = 1e-3, 4, 1e3


def _sgn(x: float) -> float:
    return float((x > 0) - (x < 0))


def _fd(q1: float, q2: float, dq1: float, dq2: float, t1: float, t2: float) -> tuple:
    a = _ARM
    m1, m2, l1, l2, g = a["m1"], a["m2"], a["l1"], a["l2"], a["g"]
    c2, s2, c12 = math.cos(q2), math.sin(q2), math.cos(q1 + q2)
    m2l1l2, m2l2l2 = m2 * l1 * l2, m2 * l2 * l2
    M11 = (m1 + m2) * l1 * l1 + m2l2l2 + 2.0 * m2l1l2 * c2
    M12 = m2l2l2 * c2  # as printed
    M22 = m2l2l2
    C11, C12, C21 = -m2l1l2 * dq2 * s2, -m2l1l2 * dq1 * dq2 * s2, m2l1l2 * dq1 * s2
    G1 = ((m1 + m2) * l1 * c2 + m2 * l2 * c12) * g  # cos q2 as printed
    G2 = m2 * l2 * c12 * g
    b1 = t1 - (C11 * dq1 + C12 * dq2) - G1 - a["Fc"][0] * _sgn(dq1)
    b2 = t2 - C21 * dq1 - G2 - a["Fc"][1] * _sgn(dq2)
    L21 = M12 / M11
    a2 = (b2 - L21 * b1) / (M22 - L21 * L21 * M11)
    return b1 / M11 - L21 * a2, a2


def _plant(x: list[float], t1: float, t2: float) -> tuple[list[float], tuple]:
    dt = H / SUBSTEPS

    def f(s: list[float]) -> list[float]:
        return [s[2], s[3], *_fd(s[0], s[1], s[2], s[3], t1, t2)]

    for _ in range(SUBSTEPS):
        k1 = f(x)
        k2 = f([xi + 0.5 * dt * ki for xi, ki in zip(x, k1, strict=True)])
        k3 = f([xi + 0.5 * dt * ki for xi, ki in zip(x, k2, strict=True)])
        k4 = f([xi + dt * ki for xi, ki in zip(x, k3, strict=True)])
        x = [
            xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)
        ]
    return x, _fd(x[0], x[1], x[2], x[3], t1, t2)


def plain_python_run(controller: str, seconds: float = 10.0) -> dict[str, Any]:
    """The closed loop of ``reference_loop.c`` in plain Python; e_abs_max, e_rms and
    whether it diverged."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {list(CONTROLLERS)}, got {controller!r}")
    N = round(seconds / H)
    w = 2.0 * math.pi
    x = [0.0, 0.0, 0.0, 0.0]  # q(0) = q_d(0) = 0, dq(0) = 0
    acc = _fd(*x, 0.0, 0.0)  # a_prev(0) = fd(x(0), tau = 0), as in reference_loop.c
    tau = [0.0, 0.0]
    emax, esq = [0.0, 0.0], [0.0, 0.0]
    vf = controller == "velocity-free"
    Mbar = (0.05, 0.04) if vf else (0.5, 0.4)
    KS, beta, alpha, psi = (5.0, 10.0), 20.0, 20.0, 1e-3
    if vf:  # K_P = beta K_S, K_D = K_S + beta
        KD, KP = tuple(ks + beta for ks in KS), tuple(beta * ks for ks in KS)
    else:
        KD, KP = (80.0, 60.0), (200.0, 180.0)
    T, L1, L2, chi = (0.01, 0.1), (1.0, 1.0), (1e-3, 1e-3), (1e-4, 1e-4)
    k1, k2, k3, gamma = 1e-4, 1.0, 3.0, 0.5
    xh1, xh2 = [x[0], x[1]], [-T[0] * x[0], -T[1] * x[1]]
    ddqh, int_e, K, dprev = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    diverged = False
    for k in range(N):
        t = k * H
        s, c = math.sin(w * t), math.cos(w * t)
        qd, dqd, ddqd = s, w * c, -w * w * s
        for i in range(2):
            q = x[i]
            e = qd - q
            if vf:
                dqh = xh2[i] + T[i] * xh1[i]
                de = dqd - dqh
                int_e[i] += H * e
                delta = de + KD[i] * e + KP[i] * int_e[i]
                S = de + KS[i] * e
                if k == 0:
                    dprev[i] = delta
                K[i] = max(0.0, K[i] + H * psi / alpha * abs(S) - (delta - dprev[i]))
                dprev[i] = delta
                desired = ddqd + KD[i] * (dqd - dqh) + KP[i] * e
                tau[i] = tau[i] - Mbar[i] * ddqh[i] + Mbar[i] * (desired + K[i] * delta)
                ex = xh1[i] - q
                v1 = -k1 * _sgn(ex)
                v2 = k2 * v1 + k3 * abs(v1) ** gamma * _sgn(v1)
                d1 = T[i] * xh1[i] + xh2[i] - L1[i] * ex + v1
                d2 = acc[i] - T[i] * xh2[i] - T[i] * T[i] * xh1[i] - L2[i] * ex
                d2 = d2 + v2 + chi[i] * _sgn(v1)
                ddqh[i] = d2 + T[i] * d1
                xh1[i] += H * d1
                xh2[i] += H * d2
            else:
                desired = ddqd + KD[i] * (dqd - x[2 + i]) + KP[i] * e
                tau[i] = tau[i] - Mbar[i] * acc[i] + Mbar[i] * desired
            emax[i] = max(emax[i], abs(e))
            esq[i] += e * e
        x, acc = _plant(x, tau[0], tau[1])
        if not all(math.isfinite(v) and abs(v) <= LIMIT for v in x):
            diverged = True
            N = k + 1
            break
    return {
        "e_abs_max": emax,
        "e_rms": [math.sqrt(v / N) for v in esq],
        "diverged": diverged,
    }


__all__ = [
    "CONTROLLERS",
    "SOURCE",
    "build_reference",
    "parallel_reference_runs",
    "plain_python_run",
    "run_reference",
]
