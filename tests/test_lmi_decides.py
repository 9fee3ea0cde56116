"""Lemma 1's check always decides (issue 21, point 2): a failed solve is retried (a
rescaled problem, the per-second form of condition 5, a second solver) before a condition
is called undecided; an undecided condition is reported as such; the verdict follows
from the decided ones; and an infeasible design target is said to be infeasible."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lmi_support import m_matrix

from symtdc.cli.main import main
from symtdc.controllers.observer import ObserverGains
from symtdc.gains_io import preset_gains
from symtdc.lmi import sampled
from symtdc.lmi._data import LemmaData
from symtdc.lmi.check import check_lemma1
from symtdc.lmi.errors import SolverError
from symtdc.lmi.sampling import Sampling, b_matrix, step_matrix


@pytest.mark.parametrize("cbar", ["0.0001", "0.001", "0.009"])
def test_the_issue_lipschitz_bounds_are_decided(cbar, capsys):
    # these exited 1, "sampled-data: max margin: solver CLARABEL failed", although
    # conditions 1-4 were decided and condition 3 fails
    assert main(["lmi", "check", "--preset", "paper", "--lipschitz", cbar]) == 3
    cap = capsys.readouterr()
    assert "solver failure" not in cap.err + cap.out
    assert "FAIL condition 3" in cap.out
    assert "ok   condition 5" in cap.out and "??" not in cap.out  # condition 5 decided


def _log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@st.composite
def observer_gains(draw) -> ObserverGains:
    n = draw(st.integers(1, 3))

    def vec(lo: float, hi: float) -> tuple[float, ...]:
        return tuple(draw(st.lists(_log_uniform(lo, hi), min_size=n, max_size=n)))

    return ObserverGains(
        T=vec(0.1, 100.0), L1=vec(0.1, 1e4), L2=vec(0.1, 1e6), chi=vec(1e-3, 100.0),
        k1=draw(_log_uniform(1e-5, 100.0)), k2=draw(_log_uniform(1e-3, 10.0)),
        k3=draw(_log_uniform(1e-3, 10.0)), gamma=draw(st.floats(0.05, 0.95)),
    )  # fmt: skip


cbars = st.one_of(st.just(0.0), _log_uniform(1e-6, 100.0))
samplings = st.builds(Sampling, st.sampled_from([1e-4, 1e-3, 1e-2]), st.integers(1, 3))


def _decided(gains: ObserverGains, cbar: float, sampling: Sampling) -> None:
    try:
        report = check_lemma1(gains, cbar, sampling=sampling)
    except SolverError as exc:  # pragma: no cover - what the test is for
        detail = exc.report.format() if exc.report is not None else ""
        pytest.fail(f"undecided for {gains}, Cbar = {cbar}, {sampling}: {exc}\n{detail}")
    assert report.verdict in ("holds", "fails")
    assert report.verdict == ("holds" if report.holds else "fails")
    # a verdict of "fails" names a decided failing condition, with its evidence
    assert report.holds or report.failing


@settings(max_examples=25, deadline=None, derandomize=True)
@given(gains=observer_gains(), cbar=cbars, sampling=samplings)
def test_random_gains_and_cbar_are_always_decided(gains, cbar, sampling):
    _decided(gains, cbar, sampling)


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(gains=observer_gains(), cbar=cbars, sampling=samplings)
def test_random_gains_and_cbar_are_always_decided_many(gains, cbar, sampling):
    _decided(gains, cbar, sampling)


@settings(max_examples=4, deadline=None, derandomize=True)
@given(gains=observer_gains(), cbar=cbars)
def test_the_command_never_exits_1_on_random_gains(gains, cbar):
    sets = [f"{k}={','.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in gains.as_dict().items()]  # fmt: skip
    argv = ["lmi", "check", "--lipschitz", repr(cbar), "--links", str(gains.n)]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) in (0, 3)


def test_normalised_m_is_the_congruence_of_m():
    # D M D, D = diag{P^-1/2, tau^-1/2 I}, computed from Phi~ must equal the dense product
    data = LemmaData.from_gains(preset_gains("paper", 2), 0.004)
    dt, p, sigma = 1e-3, np.array([0.8, 0.9, 165.0, 13.0]), 3.3e4
    tau = dt * sigma
    M = m_matrix(data, np.diag(p), tau, dt)
    D = np.diag(np.r_[1 / np.sqrt(p), np.full(2, 1 / math.sqrt(tau))])
    Mt, scale, St = sampled.normalised_m(data, p, tau, dt)
    np.testing.assert_allclose(Mt, D @ (0.5 * (M + M.T)) @ D, rtol=1e-9, atol=1e-12)
    X, Y, Z = M[:4, :4], M[:4, 4:], M[4:, 4:]
    S = X - Y @ np.linalg.solve(Z, Y.T)
    Pm = np.diag(1 / np.sqrt(p))
    np.testing.assert_allclose(St, Pm @ (0.5 * (S + S.T)) @ Pm, rtol=1e-6, atol=1e-12)
    assert scale >= np.abs(Mt).max()  # the scale bounds the matrix tested


def test_verification_does_not_depend_on_how_p_is_scaled_per_joint():
    # the issue's failure mode: a certificate with p2 << p1 contracts by 2e-4 per substep
    # but a tolerance taken in M's own coordinates refused it
    g = ObserverGains(T=(4.924905257080589,), L1=(2215.1314946496727,), L2=(96956.71008161659,),
                      chi=(0.27,), k1=0.0925, k2=1.63, k3=0.00417, gamma=0.89)  # fmt: skip
    data = LemmaData.from_gains(g, 7.42e-5)
    s = Sampling(1e-4, 2)
    search = sampled.own_certificate(data, s, "CLARABEL")
    assert search.certificate is not None and search.verification.holds
    c = search.certificate
    base = sampled.verify_sampled(data, s, np.array(c.p1), np.array(c.p2), c.sigma)
    for k in (1e-3, 1.0, 1e4):  # V and k V are the same certificate
        v = sampled.verify_sampled(data, s, k * np.array(c.p1), k * np.array(c.p2), k * c.sigma)
        assert v.holds and v.kappa == pytest.approx(base.kappa, rel=1e-9, abs=1e-12)
    assert base.kappa < 1 - 1e-4
    # and directly: V(Phi e + dt B f) <= kappa V(e) for random e and admissible f
    rng = np.random.default_rng(0)
    P = np.diag(np.r_[c.p1, c.p2])
    Phi, B = step_matrix(data.A(), s.dt), b_matrix(1)
    for _ in range(200):
        e = rng.normal(size=2)
        f = data.C * abs(e[1]) * rng.uniform(-1, 1, size=1)
        e1 = Phi @ e + s.dt * B @ f
        assert e1 @ P @ e1 <= base.kappa * (e @ P @ e) * (1 + 1e-12)


def _failing_first(monkeypatch, forms_that_fail):
    real = sampled._max_margin
    calls = []

    def patched(data, sampling, solver, form):
        calls.append((solver, form))
        if (solver, form) in forms_that_fail or form in forms_that_fail:
            raise SolverError(f"sampled-data: max margin ({form}): simulated", solver, None)
        return real(data, sampling, solver, form)

    monkeypatch.setattr(sampled, "_max_margin", patched)
    return calls


def _needs_own_certificate():
    # the paper's gains at C = 0.02: the certificate of conditions 1-4 is not that of
    # condition 5 (rho < 1, own max-margin solve needed; it fails, max lambda < 0)
    return preset_gains("paper", 2), Sampling(1e-3, 1)


def test_a_failed_substep_solve_is_retried_per_second(monkeypatch):
    g = ObserverGains(T=(4.924905257080589,), L1=(2215.1314946496727,), L2=(96956.71008161659,),
                      chi=(0.27,), k1=0.0925, k2=1.63, k3=0.00417, gamma=0.89)  # fmt: skip
    data = LemmaData.from_gains(g, 7.42e-5)
    calls = _failing_first(monkeypatch, {"substep"})
    search = sampled.own_certificate(data, Sampling(1e-4, 2), "CLARABEL")
    assert calls[:2] == [("CLARABEL", "substep"), ("CLARABEL", "per second")]
    assert search.certificate is not None and "per second" in search.certificate.source
    assert search.tried == ("CLARABEL (substep): failed",)


def test_a_condition_no_attempt_decides_is_undecided_and_a_decided_failure_wins(monkeypatch):
    g, s = _needs_own_certificate()
    calls = _failing_first(monkeypatch, {"substep", "per second"})
    report = check_lemma1(g, 0.02, sampling=s)  # condition 3 fails, decided (analytic)
    assert report.verdict == "fails" and not report.holds
    c5 = report.condition(5)
    assert c5.verdict == "undecided" and c5.evidence == "solver failure" and not c5.decided
    assert "3 attempts" in c5.detail and "SCS (per second): failed" in c5.detail
    assert [f for _, f in calls] == ["substep", "per second", "per second"]
    assert report.undecided == [f"condition 5: {c5.detail}"]
    assert "(undecided: condition 5)" in report.summary()
    d = report.as_dict()
    assert d["verdict"] == "fails" and len(d["undecided"]) == 1
    assert "??   condition 5" in report.format()
    # with gains whose conditions 1-4 hold, the same failure is a solver failure (exit 1)
    feasible = ObserverGains(T=(1.0, 2.0), L1=(5.0, 6.0), L2=(2.0, 3.0), chi=(1e-6, 1e-6),
                             k1=1e-3, k2=1e-4, k3=1e-4)  # fmt: skip
    monkeypatch.setattr(sampled, "verify_sampled", _never_holds(sampled.verify_sampled))
    with pytest.raises(SolverError, match="undecided: Lemma 1 with the sampled-data") as info:
        check_lemma1(feasible, 0.3, sampling=s)
    assert info.value.report.verdict == "undecided"
    assert all(c.holds for c in info.value.report.conditions[:4])


def _never_holds(verify):
    import dataclasses

    def patched(*a, **k):
        return dataclasses.replace(verify(*a, **k), holds=False)

    return patched


def test_min_r_is_retried_rescaled_then_with_a_second_solver(monkeypatch):
    from symtdc.lmi import solvers

    real = solvers.solve
    seen = []

    def flaky(problem, solver, what):
        seen.append((solver, float(problem.param_dict["c"].value)))
        if len(seen) == 1:
            raise SolverError(f"{what}: simulated", solver, None)
        return real(problem, solver, what)

    from symtdc.lmi import programs

    monkeypatch.setattr(programs, "solve", flaky)
    g = preset_gains("paper", 2).replace(k1=10.0)  # w = k1 k2 + k1^gamma k3 = 19.5
    data = LemmaData.from_gains(g, 0.0)
    prog = programs.LemmaProgram(data.t, data.C, l1=data.l1, l2=data.l2)
    sol = programs.MinR(prog, data.chi).solve(data.w, "CLARABEL")
    scale = data.w + max(data.chi)
    assert seen == [("CLARABEL", 1.0), ("CLARABEL", pytest.approx(1 / scale))]  # rescaled
    monkeypatch.setattr(programs, "solve", real)
    ref = programs.MinR(prog, data.chi).solve(data.w, "CLARABEL")
    assert sol.value == pytest.approx(ref.value, rel=1e-6)  # value scaled back


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--T", "10,10", "--eta-min", "1e9"], "the target is infeasible: no k1 <= k1_max"),
        (["--T", "10,10", "--eta-min", "2e6", "--k1-max", "2e6"], "the target is infeasible"),
        (
            ["--T", "10,10", "--eta-min", "0.5", "--solve-for", "chi", "--set", "k1=0.4"],
            "no k1 = 0.4 gives k1 - R >= eta_min = 0.5",
        ),
    ],
)
def test_an_unreachable_design_target_is_infeasible_not_a_solver_failure(argv, message, capsys):
    assert main(["lmi", "design", *argv]) == 3
    cap = capsys.readouterr()
    assert message in cap.out and "solver failure" not in cap.err
    assert "0 convex solves" in cap.out  # decided before any solve


def test_a_large_design_target_is_decided(capsys):
    # k1 near 1e6: min R with w ~ 1e6 failed in CLARABEL before the rescaled retry
    assert main(["lmi", "design", "--T", "10,10", "--eta-min", "5e5"]) == 0
    assert main(["lmi", "design", "--T", "10,10", "--eta-min", "9e5"]) == 3
    out = capsys.readouterr().out
    assert "no k1 <= k1_max = 1e+06 gives k1 - R >= eta_min = 900000" in out
