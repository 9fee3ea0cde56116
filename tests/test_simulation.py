"""Closed-loop simulation: integrator accuracy, the horizon, divergence, outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from symtdc.controllers import TDCGains, build_tdc, make_controller
from symtdc.errors import DimensionError, DivergenceError, ParameterError
from symtdc.layout import Field
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation import (
    IntegratorOptions,
    SimSettings,
    build_closed_loop,
    plant_step,
    simulate,
)

import reference_dynamics as ref

FRICTIONLESS = ArmParams(m=(0.5, 0.5), l=(1.0, 0.8), g=9.8)


def _scipy_interval(x0, tau, h, params=FRICTIONLESS):
    """The consistent 2-link arm integrated by scipy (independent of CasADi)."""

    def rhs(_t, x):
        M, C, G, f = ref.two_link_consistent(
            x[:2], x[2:], m=params.m, l=params.l, g=params.g, Fc=params.Fc
        )
        return np.concatenate([x[2:], np.linalg.solve(M, tau - C @ x[2:] - G - f)])

    return solve_ivp(rhs, (0, h), x0, rtol=1e-13, atol=1e-13, method="DOP853").y[:, -1]


def test_rk4_converges_with_order_four(lagrange2):
    # halving the RK4 step cuts the one-interval error by 2^4 = 16; the band [12, 20]
    # allows the O(h^5) next term at this step size
    h, x0, tau = 0.2, np.array([0.4, -0.3, 1.0, -2.0]), np.array([3.0, -1.0])
    exact = _scipy_interval(x0, tau, h)
    errs = []
    for k in (2, 4, 8):
        step = plant_step(lagrange2, h, IntegratorOptions("rk", k))
        errs.append(np.abs(np.array(step(x0, tau, FRICTIONLESS.pack())[0]).ravel() - exact).max())
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(12 < r < 20 for r in ratios), (errs, ratios)


def test_zero_order_hold_interval_matches_scipy(lagrange2, paper_arm):
    # dq stays away from 0 over the interval, so sign friction is a constant there
    h, x0, tau = 1e-3, np.array([0.1, 0.2, 1.0, 1.5]), np.array([2.0, 0.5])
    step = plant_step(lagrange2, h, IntegratorOptions("rk", 4))
    xn, a_end = (np.array(v).ravel() for v in step(x0, tau, paper_arm.pack()))
    # RK4 at h/4 = 2.5e-4 s: local error ~ (h/4)^5 * |x^(5)| ~ 1e-15
    assert_allclose(xn, _scipy_interval(x0, tau, h, paper_arm), rtol=1e-11, atol=1e-12)
    M, C, G, f = ref.two_link_consistent(xn[:2], xn[2:])
    assert_allclose(a_end, np.linalg.solve(M, tau - C @ xn[2:] - G - f), rtol=1e-12)


@pytest.mark.slow
def test_cvodes_and_idas_agree_with_rk_on_smooth_friction(paper_arm):
    model = build_model("printed", friction="tanh", friction_velocity=1e-2)
    c = build_tdc()
    out = {}
    for name in ("rk", "cvodes", "idas"):
        s = SimSettings(time=1.0, integrator=IntegratorOptions(name))
        out[name] = simulate(c, model, paper_arm, s)["q"]
    # the variable-step solvers run at reltol 1e-9; the closed loop amplifies
    # differences little over 1 s, so 1e-6 rad is a safe bound
    assert np.abs(out["cvodes"] - out["rk"]).max() < 1e-6
    assert np.abs(out["idas"] - out["rk"]).max() < 1e-6


def test_variable_step_solver_refuses_sign_friction(printed):
    with pytest.raises(ParameterError, match="cannot step through sign"):
        plant_step(printed, 1e-3, IntegratorOptions("cvodes"))


def test_horizon_equals_a_per_sample_loop(printed, paper_arm):
    # the interpreted run's chunk (the observed step's mapaccum, CasadiLoop) against the
    # closed-loop step called once per sample
    from symtdc.simulation.loop import CasadiLoop
    from symtdc.simulation.result import initial

    c = build_tdc()
    s = SimSettings(time=0.2)
    loop = build_closed_loop(c, printed, Reference.sine(2), s)
    s0, U = loop.initial_state(paper_arm), loop.inputs()
    chunk = CasadiLoop(loop, U.shape[1])
    S, Y = s0.copy(), np.empty((loop.trace.size, U.shape[1]))
    limit = np.array([s.divergence_limit])
    assert chunk.run(S, U, c.p, paper_arm.pack(), limit, initial(c.n), Y) == U.shape[1]
    x = s0
    for k in range(U.shape[1]):
        x, y = (np.asarray(a).ravel() for a in loop.step(x, U[:, k], c.p, paper_arm.pack()))
        assert_allclose(y, Y[:, k], rtol=1e-12, atol=1e-12)
    assert_allclose(x, S, rtol=1e-12, atol=1e-12)


def test_conventional_tdc_tracks_on_printed(printed, paper_arm):
    r = simulate(build_tdc(), printed, paper_arm)
    assert r.t.size == 10000 and r.diverged_at is None
    emax = np.array(r.metrics["e_abs_max"])
    assert np.all(emax < 0.2)
    # after the start-up transient (dq(0) = 0 against dq_d(0) = 2 pi) the error settles
    assert np.abs(r["e"][r.t > 2.0]).max() < 0.01


def test_same_gains_diverge_on_lagrange_with_a_clear_error(lagrange2, paper_arm):
    with pytest.raises(DivergenceError) as info:
        simulate(build_tdc(), lagrange2, paper_arm)
    err = info.value
    assert 0 < err.time < 1.0
    assert f"t = {err.time:.6g} s" in str(err)
    part = err.result
    assert part.t.size == round(err.time / 1e-3)
    assert np.isfinite(part["q"]).all()
    assert part.diverged_at == err.time


def test_tde_condition_explains_the_divergence(lagrange2, printed, paper_arm):
    # Lemma 2: ||I - M^{-1} Mbar||_2 < 1 over the range |q2| <= 1 the reference sweeps;
    # it holds on printed (max 0.78) and fails on lagrange (max 5.1)
    Mbar = np.diag(TDCGains.paper().Mbar)
    th = paper_arm.pack()
    for model, ok in ((printed, True), (lagrange2, False)):
        worst = max(
            np.linalg.norm(np.eye(2) - np.linalg.solve(np.array(model.M([0.0, q2], th)), Mbar), 2)
            for q2 in np.linspace(-1, 1, 41)
        )
        assert bool(worst < 1) is ok, (model.name, worst)


def test_metrics_match_an_independent_computation(printed, paper_arm):
    r = simulate(build_tdc(), printed, paper_arm, SimSettings(time=1.0))
    e = r["qd"] - r["q"]
    assert r.metrics["e_abs_min"] == [0.0, 0.0]  # q(0) = q_d(0): the paper's e_r starts at 0
    assert_allclose(r.metrics["e_abs_max"], np.abs(e).max(axis=0))
    assert_allclose(r.metrics["e_abs_min"], np.abs(e).min(axis=0))
    assert_allclose(r.metrics["tau_abs_max"], np.abs(r["tau"]).max(axis=0))
    assert_allclose(r.metrics["e_rms"], np.sqrt((e**2).mean(axis=0)))
    tau = r["tau"]
    assert_allclose(
        r.metrics["tau_tv"],
        [sum(abs(tau[k + 1, i] - tau[k, i]) for k in range(len(tau) - 1)) for i in range(2)],
    )


def test_difference_measurement_tracks_and_records_history(printed, paper_arm):
    r = simulate(build_tdc(measurement="difference"), printed, paper_arm, SimSettings(time=1.0))
    assert r.diverged_at is None
    # the position history in z is the measured q one sample earlier
    assert_allclose(r["q_hist"][1:, :2], r["q_meas"][:-1])


def test_noise_is_seeded_and_quantization_is_on_the_grid(printed, paper_arm):
    c = build_tdc()
    s = SimSettings(time=0.5, noise_std=1e-4, encoder_counts=4096, seed=7)
    a, b = simulate(c, printed, paper_arm, s), simulate(c, printed, paper_arm, s)
    assert_allclose(a["q"], b["q"], rtol=0, atol=0)
    counts = a["q_meas"] / (2 * np.pi / 4096)
    assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.abs(a["q_meas"] - a["q"]).max() < 2 * np.pi / 4096 / 2 + 6e-4
    other = simulate(
        c, printed, paper_arm, SimSettings(time=0.5, noise_std=1e-4, encoder_counts=4096, seed=8)
    )
    assert np.abs(other["q_meas"] - a["q_meas"]).max() > 0


def test_delay_of_two_samples_runs(printed, paper_arm):
    c = build_tdc(delay_steps=2, gains=TDCGains(Mbar=(0.3, 0.2), KD=(80, 60), KP=(200, 180)))
    r = simulate(c, printed, paper_arm, SimSettings(time=1.0))
    assert r.diverged_at is None and "ddq_hist" in r.z
    # entries by name: tau_hist_2_1 is joint 2 of the newest stored torque, tau_{k-1}
    assert_allclose(r["tau_hist_2_1"][1:], r["tau"][:-1, 1])
    assert_allclose(r["z.tau_hist_1_2"][2:], r["tau"][:-2, 0])


def test_n_link_lagrange_with_small_mbar_tracks():
    n = 3
    g = TDCGains(Mbar=(0.1, 0.05, 0.02), KD=(80,) * n, KP=(200,) * n)
    r = simulate(
        build_tdc(n=n, gains=g),
        build_model("lagrange", n),
        ArmParams.default(n),
        SimSettings(time=1.0),
    )
    assert np.all(np.array(r.metrics["e_abs_max"]) < 0.5)


def test_outputs_csv_json_png(tmp_path, printed, paper_arm):
    r = simulate(build_tdc(), printed, paper_arm, SimSettings(time=0.3))
    r.to_csv(tmp_path / "r.csv")
    data = np.genfromtxt(tmp_path / "r.csv", delimiter=",", names=True)
    assert_allclose(data["e_1"], r["e"][:, 0])
    header = (tmp_path / "r.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "q_1", "q_2"] and "z.tau_hist_2" in header
    js = json.loads(r.to_json(tmp_path / "r.json").read_text())
    assert js["metrics"]["e_abs_max"] == r.metrics["e_abs_max"]
    assert len(js["metrics"]["e_abs_min"]) == 2
    assert js["settings"]["controller"]["gains"]["KP"] == [200.0, 180.0]
    assert js["settings"]["model"]["name"] == "printed"
    r.plot(tmp_path / "r.png")
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"


def test_settings_validation(printed):
    with pytest.raises(ParameterError, match="h: must be > 0"):
        SimSettings(h=-1e-3)
    with pytest.raises(ParameterError, match="jit"):
        SimSettings(jit=True, integrator=IntegratorOptions("cvodes"))
    with pytest.raises(ParameterError, match="built for h"):
        build_closed_loop(build_tdc(h=2e-3), printed, Reference.sine(2), SimSettings())
    with pytest.raises(DimensionError, match="joint counts"):
        build_closed_loop(build_tdc(n=3), printed, Reference.sine(3), SimSettings())


@pytest.mark.toolchain
def test_jit_horizon_matches_interpreted(gcc, printed, paper_arm):
    c = build_tdc()
    a = simulate(c, printed, paper_arm, SimSettings(time=0.5))
    b = simulate(c, printed, paper_arm, SimSettings(time=0.5, jit=True))
    # same operations compiled with -O2 (no fast-math): agreement to rounding level
    assert_allclose(b["q"], a["q"], rtol=1e-10, atol=1e-12)


def test_divergence_time_on_lagrange_is_six_milliseconds(lagrange2, paper_arm):
    # |dq| first exceeds the 1e3 limit at t = 6 ms (docs/models.md)
    with pytest.raises(DivergenceError) as info:
        simulate(build_tdc(), lagrange2, paper_arm)
    assert info.value.time == pytest.approx(0.006)


def test_divergence_in_the_last_interval_is_caught(lagrange2, paper_arm):
    # a 6 ms run keeps samples 0..5; only the state after the last interval is bad
    with pytest.raises(DivergenceError) as info:
        simulate(build_tdc(), lagrange2, paper_arm, SimSettings(time=0.006))
    assert info.value.time == pytest.approx(0.006) and info.value.result.t.size == 6


@pytest.mark.slow
def test_solver_failure_with_a_finite_state_is_a_divergence(paper_arm):
    # with no state limit, the loop runs until CVODES gives up; that sample is reported
    model = build_model("lagrange", friction="tanh")
    s = SimSettings(integrator=IntegratorOptions("cvodes"), divergence_limit=1e300)
    with pytest.raises(DivergenceError, match="integrator 'cvodes' failed over the sample") as info:
        simulate(build_tdc(), model, paper_arm, s)
    err = info.value
    assert err.time > 0.006
    assert err.result.t.size == round(err.time / 1e-3)
    assert np.isfinite(err.result["q"]).all()


def test_non_finite_torque_from_any_controller_is_a_divergence(printed, paper_arm):
    # a contract controller written here (0/0 torque): the simulator needs no change
    def law(z, y, r, p):
        return y["q"] / (y["q"] - y["q"]), {}

    c = make_controller("nan", 2, 1e-3, 1, TDCGains.paper(), (), (Field("q", 2),), law)
    with pytest.raises(DivergenceError) as info:
        simulate(c, printed, paper_arm, SimSettings(time=0.01))
    assert info.value.time == 0.0 and info.value.result.t.size == 0


def test_custom_contract_controller_runs_unchanged(printed, paper_arm):
    # a plain PD law with an integrator in z: tau = KP e + KD (dqd - dq) + KP * int e
    def law(z, y, r, p):
        e = r["qd"] - y["q"]
        return p["KP"] * (e + 0.1 * z["ie"]) + p["KD"] * (r["dqd"] - y["dq"]), {
            "ie": z["ie"] + 1e-3 * e
        }

    g = TDCGains(Mbar=(1.0, 1.0), KD=(5.0, 5.0), KP=(50.0, 50.0))
    c = make_controller(
        "pd", 2, 1e-3, 1, g, (Field("ie", 2),), (Field("q", 2), Field("dq", 2)), law
    )
    r = simulate(c, printed, paper_arm, SimSettings(time=0.5))
    assert_allclose(r["ie"][1:], np.cumsum(1e-3 * r["e"], axis=0)[:-1], rtol=1e-12, atol=1e-15)
