"""Models against independent numpy implementations, and their physical identities."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from symtdc.errors import DimensionError, UnknownNameError
from symtdc.models import build_model, ldl_solve
from symtdc.models.checks import Box, check_properties, check_report, compare_models
from symtdc.params import ArmParams

import reference_dynamics as ref

angles = st.floats(-np.pi, np.pi)
rates = st.floats(-10, 10).filter(lambda x: abs(x) > 1e-6)


@settings(max_examples=40, deadline=None)
@given(q=st.tuples(angles, angles), dq=st.tuples(rates, rates))
def test_lagrange_matches_consistent_two_link(lagrange2, paper_arm, q, dq):
    th = paper_arm.pack()
    M, C, G, f = ref.two_link_consistent(np.array(q), np.array(dq))
    # double precision on O(1) expressions: 1e-12 relative is far above rounding
    assert_allclose(np.array(lagrange2.M(q, th)), M, rtol=1e-12, atol=1e-12)
    assert_allclose(np.array(lagrange2.C(q, dq, th)), C, rtol=1e-12, atol=1e-12)
    assert_allclose(np.array(lagrange2.G(q, th)).ravel(), G, rtol=1e-12, atol=1e-12)
    assert_allclose(np.array(lagrange2.f(dq, th)).ravel(), f, rtol=1e-12, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(q=st.tuples(angles, angles), dq=st.tuples(rates, rates), tau=st.tuples(rates, rates))
def test_printed_matches_eq48_typed_again(printed, paper_arm, q, dq, tau):
    th = paper_arm.pack()
    M, C, G, f = ref.two_link_printed(np.array(q), np.array(dq))
    assert_allclose(np.array(printed.M(q, th)), M, rtol=1e-12, atol=1e-12)
    assert_allclose(np.array(printed.C(q, dq, th)), C, rtol=1e-12, atol=1e-12)
    assert_allclose(np.array(printed.G(q, th)).ravel(), G, rtol=1e-12, atol=1e-12)
    ddq = np.linalg.solve(M, np.array(tau) - C @ np.array(dq) - G - f)
    assert_allclose(np.array(printed.fd(q, dq, tau, th)).ravel(), ddq, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_n_link_matches_jacobian_implementation(n):
    rng = np.random.default_rng(n)
    p = ArmParams(
        m=rng.uniform(0.2, 2, n),
        l=rng.uniform(0.3, 1.2, n),
        lc=rng.uniform(0.1, 0.3, n),
        I=rng.uniform(0, 0.1, n),
        g=9.81,
        Fc=rng.uniform(0, 0.1, n),
        Fv=rng.uniform(0, 0.1, n),
    )
    model = build_model("lagrange", n)
    th = p.pack()
    for _ in range(5):
        q, dq, tau = rng.uniform(-3, 3, n), rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)
        M, G = ref.n_link_M_G(q, p.m, p.l, p.lc, p.I, p.g)
        C = ref.n_link_C(q, dq, p.m, p.l, p.lc, p.I)
        f = np.asarray(p.Fc) * np.sign(dq) + np.asarray(p.Fv) * dq
        assert_allclose(np.array(model.M(q, th)), M, rtol=1e-11, atol=1e-12)
        assert_allclose(np.array(model.G(q, th)).ravel(), G, rtol=1e-11, atol=1e-12)
        # C_ref uses central differences with eps = 1e-6: truncation ~eps^2, rounding ~1e-10
        assert_allclose(np.array(model.C(q, dq, th)), C, rtol=1e-7, atol=1e-7)
        ddq = np.linalg.solve(M, tau - C @ dq - G - f)
        assert_allclose(np.array(model.fd(q, dq, tau, th)).ravel(), ddq, rtol=1e-6, atol=1e-6)
        assert_allclose(np.array(model.id(q, dq, ddq, th)).ravel(), tau, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("n", [2, 3, 6])
def test_lagrange_identities_hold(n):
    rng = np.random.default_rng(10 + n)
    p = ArmParams(m=rng.uniform(0.2, 2, n), l=rng.uniform(0.3, 1.2, n), I=rng.uniform(0, 0.1, n))
    checks = check_properties(build_model("lagrange", n), p, Box(samples=64))
    assert [c.name for c in checks if not c.passed] == []


def test_printed_fails_exactly_the_expected_identities(printed, paper_arm):
    checks = {c.name: c.passed for c in check_properties(printed, paper_arm)}
    # eq. (48) keeps M symmetric and positive definite, but its C12 and G1 misprints break
    # skew symmetry, power balance and the existence of a potential
    assert checks == {
        "M symmetric": True,
        "M positive definite": True,
        "Mdot - 2C skew-symmetric": False,
        "power balance": False,
        "G conservative": False,
    }


def test_comparison_finds_exactly_the_misprints(printed, lagrange2, paper_arm):
    diffs = compare_models(printed, lagrange2, paper_arm)
    assert sorted(d.entry for d in diffs) == ["C12", "G1", "M12", "M21"]


def test_comparison_of_a_model_with_itself_is_empty(lagrange2, paper_arm):
    assert compare_models(lagrange2, build_model("lagrange", 2), paper_arm) == []


def test_energy_is_conserved_without_friction_and_torque():
    # physical identity: T + V constant along the free, frictionless motion; RK4 over
    # 1 s with h = 1e-3 keeps the drift at O(h^4) ~ 1e-10 of the energy scale
    model = build_model("lagrange", 3)
    p = ArmParams(m=(1.0, 0.7, 0.4), l=(1.0, 0.8, 0.5), I=(0.01, 0.02, 0.03))
    th = p.pack()
    from symtdc.simulation import IntegratorOptions, plant_step

    step = plant_step(model, 1e-3, IntegratorOptions("rk", 4)).mapaccum("free", 1000)
    x0 = np.array([0.3, -0.5, 1.0, 0.5, -1.0, 2.0])
    X, _ = step(x0, np.zeros(3), th)
    X = np.hstack([x0[:, None], np.asarray(X)])
    E = np.array([float(sum(model.energy(x[:3], x[3:], th))) for x in X.T])
    assert np.ptp(E) < 1e-8 * np.abs(E).max()


def test_ldl_solve_matches_numpy():
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 8):
        B = rng.normal(size=(n, n))
        A = B @ B.T + n * np.eye(n)
        b = rng.normal(size=n)
        As, bs = ca.SX.sym("A", n, n), ca.SX.sym("b", n)
        x = ca.Function("s", [As, bs], [ldl_solve(As, bs)])(A, b)
        assert_allclose(np.array(x).ravel(), np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)


def test_forward_dynamics_stays_cheap_for_six_links():
    # the LDL^T solve and the AD Coriolis torque keep fd polynomial in n: doubling n from
    # 3 to 6 must cost less than 2^4 (a cofactor inverse would grow factorially), and fd
    # stays within a small multiple of M itself
    fd3 = build_model("lagrange", 3).fd.n_nodes()
    six = build_model("lagrange", 6)
    assert six.fd.n_nodes() < 16 * fd3
    assert six.fd.n_nodes() < 4 * six.M.n_nodes()


def test_model_name_and_size_errors():
    with pytest.raises(UnknownNameError, match="expected one of"):
        build_model("urdf")
    with pytest.raises(DimensionError, match="2-link"):
        build_model("printed", 3)


def test_docs_errata_table_is_what_the_check_finds(printed, lagrange2, paper_arm):
    from pathlib import Path

    text = (Path(__file__).parent.parent / "docs" / "models.md").read_text()
    section = text.split("## Errata of eq. (48)")[1].split("\n## ")[0]
    rows = [ln.split("|")[1].strip() for ln in section.splitlines() if ln.startswith("| ")]
    documented = [r for r in rows if r not in ("entry", "---")]
    found = compare_models(printed, lagrange2, paper_arm)
    assert documented == [d.entry for d in found]
    for d in found:
        row = next(ln for ln in section.splitlines() if ln.startswith(f"| {d.entry} |"))
        assert row.endswith(f"| {round(d.max_abs_diff, 2):g} |"), (row, d.max_abs_diff)


@pytest.mark.parametrize("n", [2, 4])
def test_dynamics_use_the_christoffel_coriolis_torque(n):
    # fd and id form C dq by AD (Mdot dq - dT/dq); it must equal the C Function times dq
    rng = np.random.default_rng(3 + n)
    p = ArmParams(m=rng.uniform(0.2, 2, n), l=rng.uniform(0.3, 1.2, n), I=rng.uniform(0, 0.1, n))
    model = build_model("lagrange", n)
    th = p.pack()
    for _ in range(5):
        q, dq = rng.uniform(-3, 3, n), rng.uniform(-5, 5, n)
        c_from_id = np.array(model.id(q, dq, np.zeros(n), th)).ravel()
        c_from_id -= np.array(model.G(q, th)).ravel() + np.array(model.f(dq, th)).ravel()
        c_from_C = np.array(model.C(q, dq, th)) @ dq
        assert_allclose(c_from_id, c_from_C, rtol=1e-11, atol=1e-11)


def test_comparison_sees_a_one_in_a_million_parameter_change(lagrange2, paper_arm):
    # m2 * (1 + 1e-6) changes every entry that m2 enters by 1e-6 relative, far above the
    # 1e-9 tolerance; f does not depend on m2
    b = paper_arm.replace(m=(0.5, 0.5 * (1 + 1e-6)))
    diffs = compare_models(lagrange2, lagrange2, paper_arm, params_b=b)
    assert sorted(d.entry for d in diffs) == [
        "C11",
        "C12",
        "C21",
        "G1",
        "G2",
        "M11",
        "M12",
        "M21",
        "M22",
    ]
    assert all(5e-7 < d.max_rel_diff < 2e-6 for d in diffs)
    report = check_report(lagrange2, paper_arm)
    assert report.clean and report.against is None


def test_report_is_not_clean_with_differences_only(lagrange2, paper_arm):
    from symtdc.models.checks import CheckReport

    base = check_report(lagrange2, paper_arm, against=build_model("lagrange", 2))
    assert base.clean
    diff = compare_models(lagrange2, lagrange2, paper_arm, params_b=paper_arm.replace(g=9.81))
    assert not CheckReport("a", "b", paper_arm, Box(), base.checks, diff).clean
