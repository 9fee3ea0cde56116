"""The whole closed loop against a loop written from the definitions, in numpy only.

The reference loop below uses its own RK4, eq. (48) typed again (reference_dynamics),
eq. (6), and the delay conventions stated in docs/simulation.md, indexed by sample time
rather than by memory buffers:

* tau_{t-L} = tau_{k-d}, the torque applied over [t_{k-d}, t_{k-d+1}) (0 before t = 0);
* ideal: ddq_{t-L} = plant acceleration at the end of that interval under tau_{k-d}
  (before t = 0: the acceleration at x(0) under zero torque);
* difference: dq_k = (q_k - q_{k-1}) / h and ddq_{t-L} the central second difference at
  t_{k-d}, with q_j = q_0 for j < 0 (warm start).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from symtdc.controllers import TDCGains, build_tdc
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.simulation import SimSettings, simulate

import reference_dynamics as ref


def _fd(x, tau):
    M, C, G, f = ref.two_link_printed(x[:2], x[2:])
    return np.linalg.solve(M, tau - C @ x[2:] - G - f)


def _rk4(x, tau, h, k):
    dt = h / k
    f = lambda x: np.concatenate([x[2:], _fd(x, tau)])  # noqa: E731
    for _ in range(k):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def sine_reference(t):
    """The paper's q_d = sin(2 pi t) on both joints, with its derivatives by hand."""
    w = 2 * np.pi
    s, c = np.sin(w * t), np.cos(w * t)
    return np.full(2, s), np.full(2, w * c), np.full(2, -(w**2) * s)


def independent_run(
    g: TDCGains, measurement: str, d: int, N: int, h=1e-3, substeps=4, reference=sine_reference
):
    """q_k and tau_k of eq. (6) on eq. (48); ``reference(t)`` gives (q_d, q̇_d, q̈_d) and
    the run starts at q(0) = q_d(0), dq(0) = 0."""
    Mb, KD, KP = (np.array(v) for v in (g.Mbar, g.KD, g.KP))
    qd0, _, _ = reference(0.0)
    x = np.concatenate([qd0, np.zeros(2)])
    a0 = _fd(x, np.zeros(2))
    taus, acc_end, qs = {}, {}, {}
    Q, TAU = [], []
    for k in range(N):
        qd, dqd, ddqd = reference(k * h)
        q = x[:2]
        qs[k] = q.copy()
        tau_L = taus.get(k - d, np.zeros(2))
        if measurement == "ideal":
            dq = x[2:]
            ddq_L = acc_end.get(k - d, a0)
        else:
            qh = lambda j: qs[max(j, 0)]  # noqa: E731
            dq = (qh(k) - qh(k - 1)) / h
            ddq_L = (qh(k - d + 1) - 2 * qh(k - d) + qh(k - d - 1)) / h**2
        tau = tau_L - Mb * ddq_L + Mb * (ddqd + KD * (dqd - dq) + KP * (qd - q))
        Q.append(q.copy())
        TAU.append(tau)
        taus[k] = tau
        x = _rk4(x, tau, h, substeps)
        acc_end[k] = _fd(x, tau)
    return np.array(Q), np.array(TAU)


@pytest.mark.parametrize(
    ("measurement", "d"), [("ideal", 1), ("ideal", 3), ("difference", 1), ("difference", 2)]
)
def test_closed_loop_matches_the_definitions(measurement, d):
    g = TDCGains.paper() if d == 1 else TDCGains(Mbar=(0.3, 0.2), KD=(80, 60), KP=(200, 180))
    N = 300
    r = simulate(
        build_tdc(gains=g, measurement=measurement, delay_steps=d),
        build_model("printed"),
        ArmParams.paper(),
        SimSettings(time=N * 1e-3),
    )
    Q, TAU = independent_run(g, measurement, d, N)
    # same arithmetic in another order: rounding ~1e-16 grows little over 300 samples in
    # q; the second difference divides by h^2 = 1e-6, so tau carries ~1e-10 relative
    assert_allclose(r["q"], Q, rtol=0, atol=1e-11)
    assert_allclose(r["tau"], TAU, rtol=1e-8, atol=1e-8)


@pytest.mark.slow
def test_paper_scenario_metrics_match_the_definitions():
    # the full 10 s paper run of conventional TDC: e_r from symtdc equals e_r from the
    # numpy loop (both on eq. (48) as printed)
    r = simulate(build_tdc(), build_model("printed"), ArmParams.paper())
    Q, _ = independent_run(TDCGains.paper(), "ideal", 1, 10000)
    e = np.sin(2 * np.pi * np.arange(10000) * 1e-3)[:, None] - Q
    assert_allclose(r.metrics["e_abs_max"], np.abs(e).max(axis=0), rtol=1e-9)
    assert_allclose(r.metrics["e_rms"], np.sqrt((e**2).mean(axis=0)), rtol=1e-9)
