"""Your own loop: the velocity-free controller as compiled C, driving a Python plant.

    python examples/realtime_loop.py [OUT_DIR]

``RealtimeController`` builds the controller exactly as ``symtdc codegen`` exports it
(the same C), loads it into Python and keeps its state in C; the loop around it is
yours. Here the plant is the paper's arm, eq. (48) as printed, written in Python and
integrated with RK4 (4 substeps per sample, torque held between samples), and the
controller reads encoders only (q). Prints the error range per joint and how far the
result is from ``symtdc simulate`` of the same run; writes realtime_loop.png to OUT_DIR
(default ./out).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from symtdc.experiment import Experiment
from symtdc.realtime import RealtimeController

M1 = M2 = 0.5  # kg, the paper's arm (ArmParams.paper())
L1, L2, G, FC = 1.0, 0.8, 9.8, 0.02


def acceleration(q1: float, q2: float, v1: float, v2: float, t1: float, t2: float):
    """ddq of eq. (48) as printed, with Coulomb friction FC sign(dq), in plain floats
    (numpy's per-call cost would dominate on two joints)."""
    c2, s2, c12 = math.cos(q2), math.sin(q2), math.cos(q1 + q2)
    m11 = (M1 + M2) * L1**2 + M2 * L2**2 + 2 * M2 * L1 * L2 * c2
    m12 = M2 * L2**2 * c2
    m22 = M2 * L2**2
    k = M2 * L1 * L2 * s2
    b1 = t1 + k * v2 * v1 + k * v1 * v2 * v2 - ((M1 + M2) * L1 * c2 + M2 * L2 * c12) * G
    b2 = t2 - k * v1 * v1 - M2 * L2 * c12 * G
    b1 -= FC * ((v1 > 0) - (v1 < 0))
    b2 -= FC * ((v2 > 0) - (v2 < 0))
    det = m11 * m22 - m12 * m12
    return (m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det


def rk4(x: list[float], tau: np.ndarray, h: float, substeps: int = 4) -> list[float]:
    """x = [q1, q2, dq1, dq2] over one sample with the torque held (RK4)."""
    dt = h / substeps
    t1, t2 = float(tau[0]), float(tau[1])

    def f(s: list[float]) -> list[float]:
        return [s[2], s[3], *acceleration(*s, t1, t2)]

    for _ in range(substeps):
        k1 = f(x)
        k2 = f([a + dt / 2 * b for a, b in zip(x, k1, strict=True)])
        k3 = f([a + dt / 2 * b for a, b in zip(x, k2, strict=True)])
        k4 = f([a + dt * b for a, b in zip(x, k3, strict=True)])
        x = [
            a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        ]
    return x


def main(out: Path) -> None:
    experiment = Experiment.from_fields(
        controller="velocity-free", measurement="difference", time=10.0
    )
    ctrl = RealtimeController.from_experiment(experiment)
    print(f"y = {ctrl.y_layout.names}, r = {ctrl.r_layout.names}, backend {ctrl.backend}")
    h, samples = ctrl.h, round(10.0 / ctrl.h)
    x = [0.0, 0.0, 0.0, 0.0]  # q(0) = q_d(0), dq(0) = 0
    t = np.arange(samples) * h
    w = 2 * np.pi
    qd = np.sin(w * t)  # the reference sin(2 pi t) on both joints, and its derivatives
    R = np.stack([qd, qd, w * np.cos(w * t), w * np.cos(w * t), -w * w * qd, -w * w * qd], 1)
    e = np.empty((samples, 2))
    tau = np.empty(2)
    ctrl.reset()
    for k in range(samples):
        q = np.array(x[:2])
        ctrl.step(q, R[k], out=tau)  # y = q (encoders); tau written in place
        e[k] = R[k, :2] - q
        x = rk4(x, tau, h)
    lo, hi = np.abs(e).min(axis=0), np.abs(e).max(axis=0)
    for i in range(2):
        print(f"e_r{i + 1} = {lo[i]:.4g} ~ {hi[i]:.4g} rad")
    ref = experiment.run().metrics["e_abs_max"]
    print(f"max |e| against symtdc simulate of the same run: {np.max(np.abs(hi - ref)):.2e} rad")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
    ax.plot(t, e, label=["e_1", "e_2"])
    ax.set(xlabel="t (s)", ylabel="q_d - q (rad)", title="velocity-free, compiled, own loop")
    ax.legend()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "realtime_loop.png", dpi=100)
    print(f"wrote {out / 'realtime_loop.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
