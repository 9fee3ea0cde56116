"""Condition 5, the sampled-data condition: numbers against hand formulas and numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lmi_support import m_matrix

from symtdc.cli.main import main
from symtdc.controllers import ObserverGains
from symtdc.lmi import Sampling, check_lemma1
from symtdc.lmi._data import LemmaData
from symtdc.lmi.sampled import verify_sampled
from symtdc.lmi.sampled_bound import switching_bound

EXAMPLE = ObserverGains(T=(10, 10), L1=(2500, 2500), L2=(1000, 1000), chi=(1e-4, 1e-4), k1=0.3)
EXAMPLE_SETS = ["--set", "T=10,10", "--set", "L1=2500,2500", "--set", "L2=1000,1000",
                "--set", "k1=0.3"]  # fmt: skip
DESIGNED = ObserverGains(T=(10, 10), L1=(10.32040284,) * 2, L2=(26.65858573,) * 2,
                         chi=(1e-4, 1e-4), k1=0.2670012439)  # fmt: skip


def rho_by_hand(t: float, l1: float, l2: float, h: float) -> float:
    """Spectral radius of the 2 × 2 [[1 + h (t − l1), h], [−h (t² + l2), 1 − h t]]."""
    a, b, c, d = 1 + h * (t - l1), h, -h * (t * t + l2), 1 - h * t
    tr, det = a + d, a * d - b * c
    disc = tr * tr - 4 * det
    if disc >= 0:
        return max(abs((tr + math.sqrt(disc)) / 2), abs((tr - math.sqrt(disc)) / 2))
    return math.sqrt(det)


def test_the_issues_example_fails_condition_5_with_rho_1_49():
    rep = check_lemma1(EXAMPLE, 0.0, sampling=Sampling(1e-3, 1))
    assert [c.name for c in rep.conditions] == ["1", "2", "3", "4", "5"]
    assert all(rep.condition(k).holds for k in "1234")  # Lemma 1 as printed holds
    c5 = rep.condition(5)
    assert not c5.holds and c5.evidence == "spectral radius"
    rho = rho_by_hand(10, 2500, 1000, 1e-3)
    assert round(rho, 2) == 1.49
    np.testing.assert_allclose(rep.sampled.rho, rho, rtol=1e-12)
    assert "rho(Phi) = 1.49" in rep.summary() and "sampled-data" in c5.expression


def test_cli_check_exits_3_and_continuous_only_keeps_the_papers_verdict(capsys):
    assert main(["lmi", "check", *EXAMPLE_SETS]) == 3
    out = capsys.readouterr().out
    assert "FAIL condition 5: sampled-data (h = 0.001 s" in out and "rho(Phi) = 1.49" in out
    assert main(["lmi", "check", *EXAMPLE_SETS, "--continuous-only"]) == 0
    assert "condition 5" not in capsys.readouterr().out
    # two substeps halve dt: dt (l1 - t) = 1.245 < 2 and the sampled linear part is stable
    assert main(["lmi", "check", *EXAMPLE_SETS, "--substeps", "2"]) == 0


def test_require_lmi_refuses_the_example(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["simulate", "--controller", "velocity-free", *EXAMPLE_SETS, "--require-lmi",
            "--time", "2", "--quiet"]  # fmt: skip
    assert main(args) == 3
    err = capsys.readouterr().err
    assert "refusing to run" in err and "condition 5" in err and "1.49" in err


def test_h_rho_is_where_the_spectral_radius_reaches_one():
    rep = check_lemma1(EXAMPLE, 0.0, sampling=Sampling(1e-3, 1))
    h_rho = rep.sampled.h_rho
    for h, below in ((h_rho * (1 - 1e-6), True), (h_rho * (1 + 1e-6), False)):
        assert (rho_by_hand(10, 2500, 1000, h) < 1) is below
    # three substeps: substeps times the one-substep bound
    rep3 = check_lemma1(EXAMPLE, 0.0, sampling=Sampling(1e-3, 3))
    np.testing.assert_allclose(rep3.sampled.h_rho, 3 * h_rho, rtol=1e-12)


@pytest.mark.parametrize("cbar", [0.0, 1.0])
def test_certificate_contracts_every_sampled_error_and_h_max_is_its_edge(cbar):
    g = DESIGNED  # with Cbar = 1 conditions 1-4 fail and condition 5 has its own P
    s = Sampling(1e-3, 1)
    rep = check_lemma1(g, cbar, sampling=s)
    c5 = rep.condition(5)
    assert c5.holds and c5.evidence == "certificate"
    cert, ver = rep.sampled.certificate, rep.sampled.verification
    data = LemmaData.from_gains(g, cbar)
    p = np.r_[cert.p1, cert.p2]
    P = np.diag(p)
    Phi = np.eye(4) + s.dt * data.A()
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(2000):  # V(Phi e + dt B dF) <= kappa V(e) for admissible dF
        e = rng.normal(size=4) * rng.choice([1e-2, 1, 1e2], size=4)
        dF = rng.normal(size=2)
        dF *= cbar * np.linalg.norm(e[2:]) / max(np.linalg.norm(dF), 1e-300) * rng.uniform()
        e1 = Phi @ e + s.dt * np.r_[0, 0, dF]
        worst = max(worst, (e1 @ P @ e1) / (e @ P @ e))
    assert worst <= ver.kappa * (1 + 1e-12)
    assert 1 - worst >= 0.5 * (1 - ver.kappa)  # and kappa is not far from the truth
    # h_max: M < 0 just below it and not just above it (P and sigma' = tau/dt fixed)
    for h, neg in ((ver.h_max * (1 - 1e-4), True), (ver.h_max * (1 + 1e-4), False)):
        M = m_matrix(data, P, h * cert.sigma, h)
        assert bool(np.linalg.eigvalsh(M).max() < 0) is neg


def test_the_papers_gains_pass_condition_5_but_not_condition_3():
    rep = check_lemma1(ObserverGains.paper(), 0.0, sampling=Sampling())
    assert rep.condition(5).holds and not rep.condition(3).holds
    assert rep.sampled.same_as_lemma
    np.testing.assert_allclose(rep.sampled.rho, max(
        rho_by_hand(t, 1.0, 1e-3, 1e-3) for t in (0.01, 0.1)), rtol=1e-12)  # fmt: skip


def test_switching_bound_tends_to_the_continuous_one():
    # as dt -> 0 the bound's R_d tends to 2 ||p2 (w + chi)|| / Lambda <= R of eq. (29)
    rep = check_lemma1(DESIGNED, 0.0, sampling=Sampling(1e-6, 1))
    data = LemmaData.from_gains(DESIGNED, 0.0)
    cert = rep.sampled.certificate
    ver = verify_sampled(data, Sampling(1e-6, 1), np.asarray(cert.p1), np.asarray(cert.p2), 0.0)
    bound = switching_bound(data, Sampling(1e-6, 1), np.asarray(cert.p1), np.asarray(cert.p2), ver)
    lam = rep.verification.Lambda
    limit = 2 * np.linalg.norm(np.asarray(cert.p2) * (data.w + data.chi)) / lam
    np.testing.assert_allclose(bound.R_d, limit, rtol=1e-2)
    assert bound.R_d <= rep.verification.R * (1 + 1e-2)


def test_design_without_options_passes_all_five(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["lmi", "design", "--json", "d.json"]) == 0
    out = capsys.readouterr().out
    assert "Lemma 1 with the sampled-data condition holds" in out
    assert "chosen T" in out and "t_min = Cbar + k2 sqrt(n) = 1.414" in out
    assert main(["lmi", "check", "--observer-gains", "d.json"]) == 0


def test_bad_sampling_is_an_input_error(capsys):
    assert main(["lmi", "check", "--h", "0"]) == 2
    assert "h" in capsys.readouterr().err
    assert main(["lmi", "check", "--substeps", "0"]) == 2
