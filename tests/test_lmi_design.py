"""lmi.design_gains against closed forms (C̄ = 0, L free) and a check of every design."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from symtdc.controllers import ObserverGains
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.lmi import DesignSpec, check_lemma1, design_gains

BASE = ObserverGains.paper()  # k2 = 1, k3 = 3, gamma = 0.5, chi = 1e-4


def w(k1, g=BASE):
    return k1 * g.k2 + k1**g.gamma * g.k3


def closed_form_k1(t, chi, eta, g=BASE, shift=0.0):
    """C̄ = 0 with L free: min R = w(k1) ||1/(t - shift)|| + ||chi/(t - shift)|| (docs/lmi.md)."""
    a = np.linalg.norm(1 / (np.asarray(t) - shift))
    b = np.linalg.norm(np.asarray(chi) / (np.asarray(t) - shift))
    return brentq(lambda k: k - w(k, g) * a - b - eta, 1e-9, 1e6, xtol=1e-14, rtol=1e-13)


def test_smallest_k1_matches_the_closed_form():
    res = design_gains(BASE, DesignSpec(eta_min=0.01), T=(10.0, 10.0))
    assert res.ok, res.reason
    k1 = closed_form_k1((10.0, 10.0), BASE.chi, 0.01 * (1 + 1e-4))
    np.testing.assert_allclose(res.gains.k1, k1, rtol=1e-6)
    assert res.check.holds
    assert res.check.condition(3).margin >= 0.01
    # the design's certificate, re-verified by the check's own numbers
    assert res.verification.eta >= 0.01 and res.verification.holds["1"]


def test_decay_margin_is_met_without_costing_r_when_l_is_free():
    # C̄ = 0, L free: Q + alpha P <= 0 only needs alpha < 2 t on the (2, 2) entries and a
    # larger l1, so min R, hence k1*, is the closed form without the margin
    t = (2.0, 3.0)
    g = BASE.replace(k2=0.1, k3=0.2)
    res = design_gains(g, DesignSpec(eta_min=0.01, decay_min=1.0), T=t)
    assert res.ok, res.reason
    k1 = closed_form_k1(t, BASE.chi, 0.01 * (1 + 1e-4), g=g)
    np.testing.assert_allclose(res.gains.k1, k1, rtol=1e-5)
    np.testing.assert_allclose(res.verification.eta, 0.01, rtol=1e-3)  # k1 is the smallest
    assert res.verification.decay_rate >= 1.0 * (1 - 1e-6)
    assert res.verification.cond4_margin >= 1.0 * (1 - 1e-6)  # condition 4 margin >= alpha
    # with L fixed (objective decay), the margin is a constraint on P only; still met
    d = design_gains(g, DesignSpec(eta_min=0.01, decay_min=1.0, objective="decay"), T=t)
    assert d.ok and d.verification.decay_rate >= 1.0 * (1 - 1e-6)
    np.testing.assert_allclose(d.verification.eta, 0.01, rtol=1e-3)


def test_no_k1_works_at_the_papers_t_and_k2():
    res = design_gains(BASE)
    assert not res.ok and res.gains is None
    assert "no k1 works" in res.reason and "0.00995" in res.reason  # k2 < 1 / ||1/t||


@pytest.mark.parametrize(("k2", "ok"), [(0.69, True), (0.72, False)])
def test_k2_threshold_is_one_over_norm_of_inverse_t(k2, ok):
    # t = (1, 1): a k1 exists iff k2 < 1 / sqrt(2) = 0.7071
    res = design_gains(BASE.replace(k2=k2, k3=0.1), DesignSpec(eta_min=1e-3), T=(1.0, 1.0))
    assert res.ok is ok, res.reason
    if ok:
        g = BASE.replace(k2=k2, k3=0.1)
        np.testing.assert_allclose(
            res.gains.k1, closed_form_k1((1.0, 1.0), BASE.chi, 1e-3 * (1 + 1e-4), g=g), rtol=1e-5
        )


def test_largest_chi_for_a_given_k1_matches_the_closed_form():
    g = BASE.replace(k1=1.0)
    res = design_gains(g, DesignSpec(eta_min=0.05, solve_for="chi"), T=(10.0, 20.0))
    assert res.ok, res.reason
    inv = np.linalg.norm(1 / np.array([10.0, 20.0]))
    c = (1.0 - 0.05 * (1 + 1e-4)) / inv - w(1.0)
    # rtol: the interior-point solution of min ||p2|| is good to ~1e-6 relative here
    np.testing.assert_allclose(res.gains.chi, (c * (1 - 1e-6),) * 2, rtol=1e-5)
    np.testing.assert_allclose(res.check.condition(3).margin, 0.05, rtol=1e-3)
    bad = design_gains(BASE.replace(k1=0.1), DesignSpec(eta_min=0.05, solve_for="chi"), T=(10, 20))
    assert not bad.ok and "no chi > 0 works" in bad.reason


def test_decay_objective_beats_the_r_objective_on_decay():
    spec = {"eta_min": 0.01, "l1_max": 50.0}
    r = design_gains(BASE, DesignSpec(objective="R", **spec), T=(10.0, 10.0))
    d = design_gains(BASE, DesignSpec(objective="decay", **spec), T=(10.0, 10.0))
    assert r.ok and d.ok
    assert d.verification.decay_rate > r.verification.decay_rate
    assert np.all(np.asarray(d.gains.L1) <= 50.0 * (1 + 1e-9))


@pytest.mark.parametrize("n", [2, 3, 6, 10])
def test_design_with_lipschitz_bound_for_any_n(n):
    base = ObserverGains.default(n)
    res = design_gains(base, DesignSpec(lipschitz=1.0, eta_min=0.01), T=(5.0,) * n)
    assert res.ok, res.reason
    chk = check_lemma1(res.gains, 1.0)
    assert chk.holds and chk.condition(3).margin >= 0.01 * (1 - 1e-6)
    assert np.all(np.asarray(res.gains.L1) > 5.0)


def test_t_grid_keeps_the_smallest_k1():
    res = design_gains(BASE, DesignSpec(eta_min=0.01), T=(1.0, 1.0), T_grid=[1, 2, 5, 10])
    assert res.ok
    rows = res.grid
    assert [r["ok"] for r in rows] == [False, True, True, True]
    k1s = [r["k1"] for r in rows if r["ok"]]
    assert res.gains.k1 == min(k1s) and res.gains.T == (10.0, 10.0)


def test_t_at_or_below_lipschitz_is_reported():
    res = design_gains(BASE, DesignSpec(lipschitz=20.0), T=(10.0, 30.0))
    assert not res.ok and "t_1 = 10 <= Cbar = 20" in res.reason


def test_design_json_holds_observer_gains_as_dict():
    import json

    res = design_gains(BASE, DesignSpec(eta_min=0.01), T=(10.0, 10.0))
    d = json.loads(json.dumps(res.as_dict(), allow_nan=False))
    assert set(d["gains"]) == {"T", "L1", "L2", "chi", "k1", "k2", "k3", "gamma"}
    assert ObserverGains(**{k: tuple(v) if isinstance(v, list) else v
                            for k, v in d["gains"].items()}) == res.gains  # fmt: skip
    assert d["check"]["holds"] and d["set_args"][0].startswith("--set T=10,10")


@pytest.mark.parametrize(
    ("kwargs", "exc", "text"),
    [
        ({"eta_min": 0.0}, ParameterError, "eta_min"),
        ({"decay_min": -1.0}, ParameterError, "decay_min"),
        ({"l2_min": 2.0, "l2_max": 1.0}, ParameterError, "l2_min"),
        ({"objective": "fast"}, UnknownNameError, "objective"),
        ({"solve_for": "k2"}, UnknownNameError, "solve_for"),
        ({"lipschitz": -0.1}, ParameterError, "lipschitz"),
    ],
)
def test_bad_design_spec(kwargs, exc, text):
    with pytest.raises(exc, match=text):
        DesignSpec(**kwargs)


def test_bad_design_arguments():
    with pytest.raises(ParameterError, match="l1_max"):
        design_gains(BASE, DesignSpec(l1_max=5.0), T=(10.0, 10.0))
    with pytest.raises(ParameterError, match="T"):
        design_gains(BASE, T=(1.0, -1.0))
    with pytest.raises(ParameterError, match="T_grid"):
        design_gains(BASE, T=(1.0, 1.0), T_grid=[0.0])
    with pytest.raises(UnknownNameError, match="solver"):
        design_gains(BASE, solver="GLPK")
