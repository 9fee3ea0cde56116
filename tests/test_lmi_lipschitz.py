"""Lipschitz bound C̄ and the interval evaluator, against independent numpy dynamics."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.lmi import lipschitz_bound
from symtdc.lmi.interval import IntervalFunction, IntervalUnsupportedError
from symtdc.lmi.lipschitz import jacobian_function
from symtdc.params import ArmParams

from reference_dynamics import two_link_printed


def fd_jacobian(q, dq, eps=1e-6):
    """dF/d dq by central differences of eq. (48) typed again (friction: zero slope a.e.)."""

    def F(v):
        M, C, G, _ = two_link_printed(q, v)
        return np.linalg.solve(M, -C @ v - G)

    cols = [(F(dq + eps * e) - F(dq - eps * e)) / (2 * eps) for e in np.eye(2)]
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("F", ["paper", "tde"])
def test_variants_without_x2_give_zero_and_say_why(F):
    rep = lipschitz_bound(F)
    assert rep.used == 0.0 and rep.used_kind == "guaranteed"
    assert "does not depend on x2" in rep.reason


def test_jacobian_matches_finite_differences_of_independent_dynamics():
    J = jacobian_function("printed", 2, ArmParams.default(2))
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-6, 6, 2)
        np.testing.assert_allclose(
            np.asarray(J(q, dq).full()), fd_jacobian(q, dq), rtol=1e-6, atol=1e-6
        )
    # it does not depend on tau (F is affine in tau)
    q, dq, tau = ca.SX.sym("q", 2), ca.SX.sym("dq", 2), ca.SX.sym("tau", 2)
    from symtdc.models import build_model

    Fx = build_model("printed").fd(q, dq, tau, ca.DM(ArmParams.default(2).pack()))
    assert not ca.depends_on(ca.jacobian(Fx, dq), tau)


def test_model_bound_encloses_independent_samples():
    rep = lipschitz_bound("model", q_max=1.2, dq_max=7.0, samples=3000, max_boxes=50_000)
    assert rep.guaranteed is not None and rep.used_kind == "guaranteed"
    assert rep.sampled_sup <= rep.guaranteed
    assert rep.guaranteed <= 1.05 * rep.sampled_sup  # the bound is tight where it converged
    rng = np.random.default_rng(5)
    worst = max(
        np.linalg.norm(fd_jacobian(rng.uniform(-1.2, 1.2, 2), rng.uniform(-7, 7, 2)), 2)
        for _ in range(3000)
    )
    assert worst <= rep.guaranteed
    assert worst <= rep.sampled_sup * (1 + 1e-3)  # sampling found at least as bad a point
    # C̄ grows with the velocity box (Coriolis terms are at least linear in dq)
    small = lipschitz_bound("model", q_max=1.2, dq_max=3.5, samples=3000, max_boxes=50_000)
    assert small.sampled_sup < rep.sampled_sup
    assert rep.discontinuity > 0 and "not Lipschitz" in rep.notes[0]


def test_budget_exhausted_is_reported_and_still_an_upper_bound():
    rep = lipschitz_bound("model", samples=500, max_boxes=64)
    assert "budget" in rep.guaranteed_method
    assert rep.guaranteed is None or rep.guaranteed >= rep.sampled_sup


def _sample_inside(f, lo, hi, rng, draws=100):
    vals = []
    for _ in range(draws):
        u = lo + (hi - lo) * rng.uniform(0, 1, lo.shape)
        vals.append(np.asarray(f.map(lo.shape[1])(u).full()))
    return np.stack(vals)


def test_interval_evaluator_encloses_every_point_of_every_box():
    x = ca.SX.sym("x", 2)
    e = ca.vertcat(
        ca.sin(x[0]) * x[1] ** 2 / (1.5 + ca.cos(x[0])),
        ca.sqrt(x[1] ** 2 + 1) - x[0] * x[1],
        ca.tanh(x[0]) ** 3 - ca.exp(-(x[1] ** 2)),
        ca.fabs(x[0] - x[1]) + ca.fmax(x[0], 2 * x[1]) - 1 / (3 + x[0] ** 2),
        ca.cos(3 * x[0] + 1) * ca.sin(x[1] - 2),
    )
    f = ca.Function("f", [x], [e])
    IF = IntervalFunction(f)
    rng = np.random.default_rng(1)
    c, r = rng.uniform(-4, 4, (2, 500)), rng.uniform(0, 2, (2, 500))
    lo, hi = c - r, c + r
    ((olo, ohi),) = IF([(lo, hi)])
    vals = _sample_inside(f, lo, hi, rng)
    assert np.all(vals >= olo) and np.all(vals <= ohi)
    # a box of zero width encloses its point within a few ulps
    ((plo, phi),) = IF([(c, c)])
    v = np.asarray(f.map(500)(c).full())
    assert np.all(plo <= v) and np.all(v <= phi)
    assert np.max((phi - plo) / (1 + np.abs(v))) < 1e-12


def test_interval_evaluator_refuses_unknown_operations():
    x = ca.SX.sym("x")
    with pytest.raises(IntervalUnsupportedError, match="OP_"):
        IntervalFunction(ca.Function("f", [x], [ca.erfinv(x)]))
    with pytest.raises(IntervalUnsupportedError, match="SX"):
        IntervalFunction(ca.Function("g", [ca.MX.sym("y")], [ca.MX.sym("y") * 0]))


@pytest.mark.parametrize(
    ("kwargs", "exc", "text"),
    [
        ({"F": "exact"}, UnknownNameError, "F"),
        ({"F": "model", "q_max": -1.0}, ParameterError, "q_max"),
        ({"F": "model", "dq_max": (1.0, 2.0, 3.0)}, DimensionError, "dq_max"),
        ({"F": "model", "samples": 0}, ParameterError, "samples"),
        ({"F": "model", "model": "urdf"}, UnknownNameError, "model"),
        ({"F": "model", "friction": "stribeck"}, UnknownNameError, "friction"),
        ({"F": "model", "seed": -1}, ParameterError, "seed"),
    ],
)
def test_bad_input(kwargs, exc, text):
    with pytest.raises(exc, match=text):
        lipschitz_bound(**kwargs)
