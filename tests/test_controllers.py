"""The contract, the TDE front end and eq. (6) against a hand evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from symtdc.controllers import TDCGains, build_controller, build_tdc
from symtdc.errors import DimensionError, ParameterError, UnknownNameError

RNG = np.random.default_rng(42)


def _running_memory(c):
    """Random memory of a controller that has been running (history primed)."""
    z = RNG.normal(size=c.z_layout.size)
    if "primed" in c.z_layout.names:
        z[c.z_layout.slice("primed")] = 1.0
    return z


def _eq6(tau_L, ddq_L, q, dq, r, g: TDCGains):
    qd, dqd, ddqd = np.split(r, 3)
    Mb, KD, KP = (np.array(x) for x in (g.Mbar, g.KD, g.KP))
    return tau_L - Mb * ddq_L + Mb * (ddqd + KD * (dqd - dq) + KP * (qd - q))


def test_contract_names_and_layouts():
    c = build_tdc()
    assert c.step.name_in() == ["z", "y", "r", "p"]
    assert c.step.name_out() == ["tau", "z_next"]
    assert c.y_layout.names == ("q", "dq", "ddq_prev")
    assert c.p_layout.names == ("Mbar", "KD", "KP")
    assert_allclose(c.p, [0.5, 0.4, 80, 60, 200, 180])


@pytest.mark.parametrize("d", [1, 2, 4])
def test_ideal_tdc_is_eq6_with_consistent_delayed_pair(d):
    g = TDCGains(Mbar=(0.7, 0.3), KD=(10.0, 20.0), KP=(30.0, 40.0))
    c = build_tdc(gains=g, delay_steps=d)
    z = _running_memory(c)
    y = RNG.normal(size=6)
    r = RNG.normal(size=6)
    tau, zn = (np.array(a).ravel() for a in c.step(z, y, r, c.p))
    zb = c.z_layout.unpack(z)
    q, dq, a_now = y[:2], y[2:4], y[4:]
    tau_L = zb["tau_hist"].reshape(2, d, order="F")[:, d - 1] if d > 1 else zb["tau_hist"]
    # acceleration reading paired with tau_{k-d}: taken d-1 samples ago
    ddq_L = a_now if d == 1 else zb["ddq_hist"].reshape(2, d - 1, order="F")[:, d - 2]
    assert_allclose(tau, _eq6(tau_L, ddq_L, q, dq, r, g), rtol=1e-13, atol=1e-13)
    znb = c.z_layout.unpack(zn)
    hist = znb["tau_hist"].reshape(2, d, order="F") if d > 1 else znb["tau_hist"][:, None]
    assert_allclose(hist[:, 0], tau)
    if d > 1:
        old = zb["tau_hist"].reshape(2, d, order="F")
        assert_allclose(hist[:, 1:], old[:, :-1])


@pytest.mark.parametrize("d", [1, 3])
def test_difference_tdc_uses_backward_differences(d):
    h = 2e-3
    g = TDCGains.paper()
    c = build_tdc(h=h, measurement="difference", delay_steps=d)
    assert c.y_layout.names == ("q",)
    z = _running_memory(c)
    qk = RNG.normal(size=2)
    r = RNG.normal(size=6)
    tau, zn = (np.array(a).ravel() for a in c.step(z, qk, r, c.p))
    zb = c.z_layout.unpack(z)
    Q = [qk] + [zb["q_hist"][:, k] for k in range(d + 1)]
    tau_hist = zb["tau_hist"] if d == 1 else zb["tau_hist"][:, d - 1]
    dq = (Q[0] - Q[1]) / h
    ddq_L = (Q[d - 1] - 2 * Q[d] + Q[d + 1]) / h**2
    assert_allclose(tau, _eq6(tau_hist, ddq_L, qk, dq, r, g), rtol=1e-12)
    assert_allclose(c.z_layout.unpack(zn)["q_hist"][:, 0], qk)


def test_difference_acceleration_is_exact_on_a_parabola():
    # the central second difference is exact for quadratics: q = a t^2 gives ddq = 2a
    h, a = 1e-3, np.array([0.3, -1.2])
    c = build_tdc(h=h, measurement="difference", gains=TDCGains(Mbar=(1, 1), KD=(0, 0), KP=(0, 0)))
    t = 5 * h
    past = np.concatenate([a * (t - h) ** 2, a * (t - 2 * h) ** 2])
    z = c.z_layout.pack({"tau_hist": np.zeros(2), "q_hist": past, "primed": 1.0})
    tau, _ = c.step(z, a * t**2, np.zeros(6), c.p)
    assert_allclose(np.array(tau).ravel(), -2 * a, rtol=1e-6)  # tau = -Mbar ddq_L


@pytest.mark.parametrize(("measurement", "d"), [("difference", 1), ("difference", 3), ("ideal", 3)])
def test_warm_start_fills_the_history_on_the_first_step(measurement, d):
    g = TDCGains(Mbar=(0.7, 0.3), KD=(10.0, 20.0), KP=(30.0, 40.0))
    c = build_tdc(gains=g, measurement=measurement, delay_steps=d)
    y = RNG.normal(size=c.y_layout.size)
    r = RNG.normal(size=6)
    tau, zn = (np.array(a).ravel() for a in c.step(c.z0(), y, r, c.p))
    yb = c.y_layout.unpack(y)
    if measurement == "difference":
        # history = q_0 everywhere: no velocity and no acceleration at the first step
        expected = _eq6(np.zeros(2), np.zeros(2), yb["q"], np.zeros(2), r, g)
    else:
        # the first d pairs are (tau = 0, first acceleration reading)
        expected = _eq6(np.zeros(2), yb["ddq_prev"], yb["q"], yb["dq"], r, g)
    assert_allclose(tau, expected, rtol=1e-12)
    assert c.z_layout.unpack(zn)["primed"] == 1.0
    cold = build_tdc(gains=g, measurement=measurement, delay_steps=d, warm_start=False)
    assert "primed" not in cold.z_layout.names
    tau_cold = np.array(cold.step(cold.z0(), y, r, cold.p)[0]).ravel()
    assert np.abs(tau_cold - tau).max() > 1.0  # zero history is a different, literal start


def test_gain_validation_errors():
    with pytest.raises(ParameterError, match="Mbar: must be diagonal"):
        TDCGains(Mbar=[[1.0, 0.1], [0.1, 1.0]], KD=(1, 1), KP=(1, 1))
    with pytest.raises(ParameterError, match="positive definite"):
        TDCGains(Mbar=(1.0, 0.0), KD=(1, 1), KP=(1, 1))
    with pytest.raises(ParameterError, match="KP: must be >= 0"):
        TDCGains(Mbar=(1.0, 1.0), KD=(1, 1), KP=(1, -1))
    with pytest.raises(DimensionError, match="one length"):
        TDCGains(Mbar=(1.0, 1.0), KD=(1, 1, 1), KP=(1, 1))
    with pytest.raises(ParameterError, match="finite"):
        TDCGains(Mbar=(1.0, np.inf), KD=(1, 1), KP=(1, 1))
    with pytest.raises(UnknownNameError, match="unknown gain"):
        TDCGains.paper().replace(KI=(1, 1))


def test_builder_errors():
    with pytest.raises(UnknownNameError, match="expected one of"):
        build_controller("pid")
    with pytest.raises(ParameterError, match="positive integer"):
        build_tdc(delay_steps=1.5)
    with pytest.raises(ParameterError, match="positive integer"):
        build_tdc(delay_steps=0)
    with pytest.raises(ParameterError, match="h: must be > 0"):
        build_tdc(h=0.0)
    with pytest.raises(UnknownNameError, match="measurement"):
        build_tdc(measurement="kalman")
    with pytest.raises(DimensionError, match="gains are for 2 joints"):
        build_tdc(n=3, gains=TDCGains.paper())


def test_gains_replace_keeps_validation():
    g = TDCGains.paper().replace(KP=(100.0, 100.0))
    assert g.KP == (100.0, 100.0)
    assert g.Mbar == (0.5, 0.4)
