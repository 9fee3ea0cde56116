"""lmi.check_lemma1: verdicts, margins and certificates, each against an independent number.

Independent computations used here: the matrices of eq. (22)-(29) typed again with numpy
(not lmi's helpers), a brute-force minimisation of R over (P, sigma) with scipy from
numpy eigenvalues, a second solver (SCS), the closed forms of docs/lmi.md, and the sqrt(n)
scaling of R for identical joints.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize

import symtdc.lmi as lmi
from symtdc.controllers import ObserverGains, default_gains
from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.lmi import Certificate, check_lemma1, verify_certificate


def gains(t, l1, l2, chi=1e-6, k1=1e-3, k2=1e-4, k3=1e-4, gamma=0.5) -> ObserverGains:
    n = len(t)
    return ObserverGains(
        T=tuple(t), L1=tuple(l1), L2=tuple(l2), chi=(chi,) * n if np.isscalar(chi) else chi,
        k1=k1, k2=k2, k3=k3, gamma=gamma,
    )  # fmt: skip


def q_by_hand(g: ObserverGains, C: float, p1, p2, sigma) -> np.ndarray:
    """Q of eq. (26), typed from the paper: P A + A^T P + P P / sigma + phi."""
    n = len(g.T)
    T, L1, L2 = np.diag(g.T), np.diag(g.L1), np.diag(g.L2)
    A = np.vstack([np.hstack([T - L1, np.eye(n)]), np.hstack([-T @ T - L2, -T])])
    P = np.diag(np.concatenate([p1, p2]))
    phi = np.zeros((2 * n, 2 * n))
    phi[n:, n:] = sigma * C**2 * np.eye(n)
    return P @ A + A.T @ P + P @ P / sigma + phi


def r_by_hand(g: ObserverGains, p2, Lam) -> float:
    """Eq. (29) literally, with its three square roots."""
    p2 = np.asarray(p2)
    num = (
        2 * g.k1 * np.sqrt(np.sum(g.k2**2 * p2**2))
        + 2 * g.k1**g.gamma * np.sqrt(np.sum(g.k3**2 * p2**2))
        + 2 * np.sqrt(np.sum(p2**2 * np.asarray(g.chi) ** 2))
    )
    return float(num / Lam)


HURWITZ = gains((1.0, 2.0), (5.0, 6.0), (2.0, 3.0))


def test_feasible_by_construction_holds_and_certificate_checks_by_hand():
    rep = check_lemma1(HURWITZ, 0.0)
    assert rep.holds and rep.failing == []
    assert [c.verdict for c in rep.conditions] == ["holds"] * 4
    cert = rep.certificate
    Q = q_by_hand(HURWITZ, 0.0, cert.p1, cert.p2, cert.sigma)
    lam = np.linalg.eigvalsh(Q)
    assert lam.max() < 0
    assert np.all(np.asarray(cert.p1) > 0) and np.all(np.asarray(cert.p2) > 0)
    R = r_by_hand(HURWITZ, cert.p2, -lam.max())
    np.testing.assert_allclose(rep.verification.R, R, rtol=1e-10)
    np.testing.assert_allclose(rep.condition(3).margin, HURWITZ.k1 - R, rtol=1e-10)
    # condition 4 by hand: per joint, -2 p2 t + p2^2 / sigma + sigma C^2
    c4 = -2 * np.asarray(cert.p2) * HURWITZ.T + np.asarray(cert.p2) ** 2 / cert.sigma
    assert np.all(c4 < 0)
    np.testing.assert_allclose(rep.condition(4).margin, np.min(-c4 / np.asarray(cert.p2)))
    np.testing.assert_allclose(rep.condition(2).margin, 4.0)  # min(l1 - t) = 5 - 1


def test_feasible_with_positive_lipschitz():
    rep = check_lemma1(HURWITZ, 0.3)
    assert rep.holds
    cert = rep.certificate
    Q = q_by_hand(HURWITZ, 0.3, cert.p1, cert.p2, cert.sigma)
    assert np.linalg.eigvalsh(Q).max() < 0


def test_condition2_violated_on_purpose():
    g = gains((1.0, 2.0), (5.0, 1.5), (2.0, 3.0))
    rep = check_lemma1(g, 0.0)
    assert not rep.holds
    assert rep.condition(2).verdict == "fails" and rep.condition(2).evidence == "data"
    np.testing.assert_allclose(rep.condition(2).margin, -0.5)
    # Q_22 = 2 p1 (t - l1) + p1^2 / sigma > 0: condition 1 fails with it, analytically
    assert rep.condition(1).verdict == "fails" and rep.condition(1).evidence == "analytic bound"
    assert rep.certificate is None
    assert any(s.startswith("condition 2: l1_2 - t_2 = -0.5 <= 0") for s in rep.failing)


def test_lipschitz_above_min_t_makes_condition4_infeasible():
    rep = check_lemma1(HURWITZ, 1.5)  # t = (1, 2)
    assert rep.condition(4).verdict == "fails"
    np.testing.assert_allclose(rep.condition(4).margin, 2 * (1.0 - 1.5))  # AM-GM optimum
    assert rep.condition(1).verdict == "fails"
    assert rep.condition(1).margin < 0
    # just below min t, condition 4 is feasible on its own: same closed form, positive
    rep2 = check_lemma1(gains((1.0, 2.0), (50.0, 50.0), (2.0, 3.0)), 0.9)
    assert rep2.condition(4).holds


def test_dual_bound_proves_infeasibility_where_no_closed_form_does():
    # l1 > t and t > Cbar hold, yet no (P, sigma) gives Q < 0
    g = gains((1.0,), (1.05,), (50.0,))
    rep = check_lemma1(g, 0.9)
    c1 = rep.condition(1)
    assert c1.verdict == "fails" and c1.evidence == "dual bound", c1
    assert c1.margin < 0

    # brute force, numpy only: min over (p1, p2, sigma) of lambda_max(Q) / tr P
    def worst(z):
        p1, p2, sigma = np.exp(z)
        Q = q_by_hand(g, 0.9, [p1], [p2], sigma)
        return np.linalg.eigvalsh(Q).max() / (p1 + p2)

    rng = np.random.default_rng(0)
    best = min(
        minimize(worst, rng.normal(0, 3, 3), method="Nelder-Mead",
                 options={"maxiter": 4000, "xatol": 1e-12, "fatol": 1e-14}).fun
        for _ in range(40)
    )  # fmt: skip
    assert best > 0  # infeasible
    np.testing.assert_allclose(-c1.margin, best, rtol=1e-6)  # and the margin is that number


def test_paper_gains_fail_only_condition3_with_cbar_zero():
    rep = check_lemma1(ObserverGains.paper(), 0.0)
    assert [c.name for c in rep.conditions if not c.holds] == ["3"]
    c3 = rep.condition(3)
    np.testing.assert_allclose(c3.margin, 1e-4 - 5.52401, rtol=1e-5)
    assert c3.evidence == "analytic bound"
    # weak duality: a proven lower bound may not exceed the certificate's R, and is tight here
    assert rep.R_lower <= rep.verification.R * (1 + 1e-9)
    assert rep.R_lower_evidence == "dual bound"
    np.testing.assert_allclose(rep.R_lower, rep.verification.R, rtol=1e-6)
    # the closed-form bound of docs/lmi.md: w ||1/t|| + ||chi/t||
    g = ObserverGains.paper()
    w = g.k1 * g.k2 + g.k1**g.gamma * g.k3
    r_an = w * np.linalg.norm(1 / np.asarray(g.T)) + np.linalg.norm(np.asarray(g.chi) / g.T)
    assert r_an <= rep.verification.R
    assert "condition 3: k1 - R = -5.5239e+00 <= 0" in rep.failing[0]


def test_paper_gains_fail_conditions_1_3_4_with_the_model_lipschitz_bound():
    rep = check_lemma1(default_gains("velocity-free", 2), 30.0)  # ObservedGains accepted
    assert [c.name for c in rep.conditions if not c.holds] == ["1", "3", "4"]
    np.testing.assert_allclose(rep.condition(4).margin, 2 * (0.01 - 30.0))


def _brute_force_min_r(g: ObserverGains, C: float, seed: int) -> float:
    """min over (log p1, log p2, log sigma) of R from numpy eigenvalues (multi-start)."""
    n = len(g.T)

    def R(z):
        p1, p2, sigma = np.exp(z[:n]), np.exp(z[n : 2 * n]), np.exp(z[-1])
        lam = np.linalg.eigvalsh(q_by_hand(g, C, p1, p2, sigma)).max()
        return r_by_hand(g, p2, -lam) if lam < 0 else 1e6 * (1 + lam)

    rng = np.random.default_rng(seed)
    best = np.inf
    for _ in range(6):
        z0 = rng.normal(0, 1.5, 2 * n + 1)
        for _ in range(20):  # a start where Q < 0
            if R(z0) < 1e6:
                break
            z0 = rng.normal(0, 1.5, 2 * n + 1)
        res = minimize(R, z0, method="Nelder-Mead",
                       options={"maxiter": 6000, "xatol": 1e-10, "fatol": 1e-12})  # fmt: skip
        best = min(best, res.fun)
    return best


@pytest.mark.parametrize("C", [0.0, 0.4])
def test_min_r_is_the_global_minimum_brute_force(C):
    g = gains((1.0, 2.0), (4.0, 3.5), (0.5, 2.0), chi=(1e-3, 3e-3), k1=0.2, k2=0.1, k3=0.3)
    rep = check_lemma1(g, C)
    r_cvx = rep.verification.R
    r_bf = _brute_force_min_r(g, C, seed=1)
    assert r_bf >= r_cvx * (1 - 1e-6)  # nothing beats the convex optimum
    assert r_bf <= r_cvx * (1 + 2e-3)  # and a local search gets there


def _random_gains(rng: np.random.Generator, n: int) -> tuple[ObserverGains, float]:
    t = rng.uniform(0.2, 3.0, n)
    l1 = t + rng.uniform(-0.3, 4.0, n)
    l1 = np.where(l1 <= 0, 0.1, l1)
    g = ObserverGains(
        T=tuple(t), L1=tuple(l1), L2=tuple(rng.uniform(0.01, 5, n)),
        chi=tuple(rng.uniform(1e-4, 1e-2, n)), k1=float(rng.uniform(0.01, 2)),
        k2=float(rng.uniform(0.01, 0.5)), k3=float(rng.uniform(0.01, 0.5)),
        gamma=float(rng.uniform(0.2, 0.8)),
    )  # fmt: skip
    return g, float(rng.choice([0.0, rng.uniform(0, 1.0)]))


def test_scs_agrees_with_clarabel_on_random_cases():
    rng = np.random.default_rng(7)
    verdicts = []
    for _ in range(12):
        g, C = _random_gains(rng, int(rng.integers(1, 4)))
        a = check_lemma1(g, C, solver="CLARABEL")
        b = check_lemma1(g, C, solver="SCS")
        assert [c.verdict for c in a.conditions] == [c.verdict for c in b.conditions], (g, C)
        if a.verification is not None:
            np.testing.assert_allclose(b.verification.R, a.verification.R, rtol=1e-3)
        verdicts.append(a.holds)
    assert any(verdicts) and not all(verdicts)  # both kinds of case were drawn


def test_full_lmi_agrees_with_the_per_joint_decomposition():
    rng = np.random.default_rng(3)
    for _ in range(6):
        g, C = _random_gains(rng, 3)
        a = check_lemma1(g, C, form="joint")
        b = check_lemma1(g, C, form="full")
        assert [c.verdict for c in a.conditions] == [c.verdict for c in b.conditions]
        if a.verification is not None:
            np.testing.assert_allclose(b.verification.R, a.verification.R, rtol=1e-6)


def test_dual_lower_bound_never_exceeds_a_certificate():
    rng = np.random.default_rng(11)
    seen = 0
    for _ in range(15):
        g, C = _random_gains(rng, 2)
        rep = check_lemma1(g, C)
        if rep.verification is not None and rep.R_lower is not None:
            assert rep.R_lower <= rep.verification.R * (1 + 1e-9)
            seen += 1
    assert seen >= 5


@pytest.mark.parametrize("n", [2, 3, 6, 10])
def test_any_n_identical_joints_scale_r_by_sqrt_n(n):
    one = check_lemma1(gains((1.5,), (4.0,), (1.0,), chi=1e-3, k1=0.5, k2=0.05, k3=0.05), 0.2)
    g = gains((1.5,) * n, (4.0,) * n, (1.0,) * n, chi=1e-3, k1=0.5, k2=0.05, k3=0.05)
    rep = check_lemma1(g, 0.2)
    # identical joints and uniform chi: the optimal certificate is symmetric, so
    # ||p2|| = sqrt(n) p2 and Lambda is one joint's: R_n = sqrt(n) R_1
    np.testing.assert_allclose(rep.verification.R, np.sqrt(n) * one.verification.R, rtol=1e-5)
    assert rep.holds == (0.5 > np.sqrt(n) * one.verification.R)
    Q = q_by_hand(g, 0.2, rep.certificate.p1, rep.certificate.p2, rep.certificate.sigma)
    assert np.linalg.eigvalsh(Q).max() < 0


def test_tampered_certificates_are_caught():
    rep = check_lemma1(HURWITZ, 0.3)
    cert = rep.certificate
    ok = verify_certificate(HURWITZ, 0.3, cert)
    assert ok.consistent and all(ok.holds.values())
    # a P2 entry inflated: the claimed R is no longer met
    p2 = list(cert.p2)
    p2[0] *= 3
    bad = verify_certificate(HURWITZ, 0.3, dataclasses.replace(cert, p2=tuple(p2)))
    assert not bad.consistent
    # a smaller claimed R than the numbers give
    bad = verify_certificate(HURWITZ, 0.3, dataclasses.replace(cert, claimed_R=cert.claimed_R / 2))
    assert not bad.consistent and "claimed R" in bad.mismatches[0]
    # sigma far too small: P P / sigma dominates, Q is not negative definite
    bad = verify_certificate(HURWITZ, 0.3, dataclasses.replace(cert, sigma=1e-6))
    assert not bad.holds["1"] and not bad.holds["3"]
    # a negative entry of P
    p1 = list(cert.p1)
    p1[1] = -p1[1]
    bad = verify_certificate(HURWITZ, 0.3, dataclasses.replace(cert, p1=tuple(p1)))
    assert not bad.p_ok and not bad.holds["1"]
    # round trip through JSON keeps a good certificate good
    again = verify_certificate(HURWITZ, 0.3, Certificate.from_dict(rep.as_dict()["certificate"]))
    assert again.consistent and again.holds["3"]


def test_report_json_is_complete_and_finite():
    import json

    for C in (0.0, 5.0):
        d = json.loads(json.dumps(check_lemma1(HURWITZ, C).as_dict(), allow_nan=False))
        assert {"holds", "conditions", "failing", "certificate", "solver", "solves"} <= set(d)
        assert d["solver"] == "CLARABEL" and d["solves"][0]["status"] in ("optimal", "infeasible")
        assert d["solves"][0]["solve_time_s"] >= 0
        if d["certificate"]:
            assert {"P1", "P2", "sigma", "Lambda", "R", "eta"} <= set(d["certificate"])


# -- bad input, each with a clear error, before any solve --------------------------------
@pytest.fixture
def no_solve(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("a solve started")

    monkeypatch.setattr("symtdc.lmi.programs.solve", boom)


@pytest.mark.parametrize(
    ("make", "exc", "text"),
    [
        (lambda: ObserverGains(T=(1, 1), L1=(2, 2, 2), L2=(1, 1), chi=(1, 1)), DimensionError,
         "one length"),
        (lambda: ObserverGains(T=(0, 1), L1=(2, 2), L2=(1, 1), chi=(1, 1)), ParameterError, "T"),
        (lambda: ObserverGains(T=(1, 1), L1=(2, -2), L2=(1, 1), chi=(1, 1)), ParameterError,
         "L1"),
        (lambda: HURWITZ.replace(gamma=1.0), ParameterError, "gamma"),
        (lambda: HURWITZ.replace(gamma=0.0), ParameterError, "gamma"),
    ],
)  # fmt: skip
def test_bad_gains_are_rejected_by_the_gains(make, exc, text):
    with pytest.raises(exc, match=text):
        make()


@pytest.mark.parametrize(
    ("kwargs", "exc", "text"),
    [
        ({"gains": HURWITZ.replace(k1=0.0)}, ParameterError, "k1 > 0"),
        ({"gains": HURWITZ.replace(k3=0.0)}, ParameterError, "k3 > 0"),
        ({"gains": HURWITZ.replace(chi=(0.0, 1.0))}, ParameterError, "chi"),
        ({"lipschitz": -1.0}, ParameterError, "lipschitz"),
        ({"lipschitz": float("nan")}, ParameterError, "lipschitz"),
        ({"lipschitz": "x"}, ParameterError, "lipschitz"),
        ({"solver": "NOPE"}, UnknownNameError, "solver"),
        ({"solver": "OSQP"}, UnknownNameError, "SDP"),
        ({"gains": {"T": (1,)}}, ParameterError, "ObserverGains"),
        ({"form": "dense"}, UnknownNameError, "form"),
    ],
)
def test_bad_input_to_check_before_any_solve(no_solve, kwargs, exc, text):
    args = {"gains": HURWITZ, "lipschitz": 0.1, **kwargs}
    with pytest.raises(exc, match=text):
        check_lemma1(args.pop("gains"), args.pop("lipschitz"), **args)


def test_certificate_for_other_n_is_a_dimension_error():
    cert = Certificate((1.0,), (1.0,), 1.0)
    with pytest.raises(DimensionError, match="joints"):
        verify_certificate(HURWITZ, 0.0, cert)
    with pytest.raises(ParameterError, match="sigma"):
        Certificate((1.0,), (1.0,), 0.0)


def test_solver_failure_is_a_solver_error(monkeypatch):
    import cvxpy as cp

    def fail(self, *a, **k):
        raise cp.error.SolverError("simulated")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    with pytest.raises(lmi.SolverError, match="simulated") as info:
        check_lemma1(HURWITZ, 0.0)
    assert isinstance(info.value, RuntimeError) and info.value.solver == "CLARABEL"


def test_solver_limit_status_is_a_solver_error(monkeypatch):
    import cvxpy as cp

    def limit(self, *a, **k):
        self._status = "user_limit"

    monkeypatch.setattr(cp.Problem, "solve", limit)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: self._status))
    with pytest.raises(lmi.SolverError, match="user_limit"):
        check_lemma1(HURWITZ, 0.0)
