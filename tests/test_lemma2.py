"""Lemma 2 (symtdc.lemma2, ``symtdc tde check``) against hand computations in numpy."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from symtdc.lemma2 import Region, check_lemma2, scale_range, tde_norms
from symtdc.models import build_model
from symtdc.params import ArmParams

PAPER = ArmParams.paper()


def printed_M(q2: np.ndarray) -> np.ndarray:
    """Eq. (48)'s M for m1 = m2 = 0.5, l1 = 1, l2 = 0.8, written out by hand."""
    c = np.cos(q2)
    M = np.empty((q2.size, 2, 2))
    M[:, 0, 0] = (0.5 + 0.5) * 1.0 + 0.5 * 0.64 + 2 * 0.5 * 0.8 * c
    M[:, 0, 1] = M[:, 1, 0] = 0.5 * 0.64 * c
    M[:, 1, 1] = 0.5 * 0.64
    return M


def hand_norm(M: np.ndarray, mbar: np.ndarray) -> np.ndarray:
    """‖I − M⁻¹ M̄‖₂ of 2 × 2 matrices: explicit inverse, then the largest singular value
    as the root of the larger eigenvalue of XᵀX (closed form of a 2 × 2 quadratic)."""
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    inv = np.empty_like(M)
    inv[:, 0, 0], inv[:, 1, 1] = M[:, 1, 1] / det, M[:, 0, 0] / det
    inv[:, 0, 1], inv[:, 1, 0] = -M[:, 0, 1] / det, -M[:, 1, 0] / det
    X = np.eye(2) - inv * mbar
    a = (X[:, 0, 0] ** 2 + X[:, 1, 0] ** 2, X[:, 0, 1] ** 2 + X[:, 1, 1] ** 2)
    b = X[:, 0, 0] * X[:, 0, 1] + X[:, 1, 0] * X[:, 1, 1]
    tr, dt = a[0] + a[1], a[0] * a[1] - b**2
    return np.sqrt(tr / 2 + np.sqrt(tr**2 / 4 - dt))


@pytest.fixture(scope="module")
def printed():  # type: ignore[no-untyped-def]
    return build_model("printed")


def test_norms_match_the_hand_formula(printed) -> None:  # type: ignore[no-untyped-def]
    q2 = np.linspace(-np.pi, np.pi, 97)
    Q = np.column_stack([np.zeros_like(q2), q2])
    for mbar in ((0.5, 0.4), (1.0, 0.9), (0.05, 0.04)):
        ours = tde_norms(printed, PAPER, mbar, Q)
        # both are double-precision evaluations of the same closed form
        np.testing.assert_allclose(ours, hand_norm(printed_M(q2), np.array(mbar)), rtol=1e-10)


def test_worst_over_the_trajectory_is_the_dense_maximum(printed) -> None:  # type: ignore[no-untyped-def]
    rep = check_lemma2(printed, PAPER, (1.0, 0.9), region=Region(time=1.0), optimise=False)
    q2 = np.linspace(-1.0, 1.0, 200_001)  # q_d2 = sin 2πt spans [-1, 1]
    dense = hand_norm(printed_M(q2), np.array([1.0, 0.9])).max()
    # the refined worst is a local maximum: it may beat the grid only by rounding
    assert rep.trajectory.norm == pytest.approx(dense, abs=1e-9)
    assert not rep.holds and rep.margin < -1.0  # the printed AGSM M̄ fails by far


def test_paper_tdc_mbar_passes_on_printed_and_fails_on_lagrange(printed) -> None:  # type: ignore[no-untyped-def]
    ok = check_lemma2(printed, PAPER, (0.5, 0.4), region=Region(time=1.0), optimise=False)
    assert ok.holds and 0.7 < ok.worst.norm < 0.8
    bad = check_lemma2(
        build_model("lagrange"), PAPER, (0.5, 0.4), region=Region(time=1.0), optimise=False
    )
    assert not bad.holds


def test_scale_range_against_a_grid_of_factors(printed) -> None:  # type: ignore[no-untyped-def]
    q2 = np.linspace(-1.0, 1.0, 401)
    M = printed_M(q2)
    mbar = np.array([1.0, 0.9])
    lo, hi = scale_range(np.linalg.inv(M), mbar)
    assert lo == 0.0
    s = np.linspace(1e-4, 2.0, 4001)
    worst = np.array([hand_norm(M, k * mbar).max() for k in s])
    passing = s[worst < 1.0]
    # passing factors form one interval from 0, ending where the grid says
    assert passing.min() == s[0] and np.all(np.diff(passing) < 1e-3 + 1e-12)
    assert hi == pytest.approx(passing.max(), abs=s[1] - s[0])


def test_best_diagonal_beats_a_grid_search(printed) -> None:  # type: ignore[no-untyped-def]
    rep = check_lemma2(printed, PAPER, (1.0, 0.9), region=Region(time=1.0, samples=200))
    q2 = np.linspace(-1.0, 1.0, 81)
    M = printed_M(q2)
    d1, d2 = np.meshgrid(np.linspace(0.05, 1.5, 146), np.linspace(0.02, 0.8, 157))
    grid = np.array(
        [hand_norm(M, np.array([a, b])).max() for a, b in zip(d1.ravel(), d2.ravel(), strict=True)]
    )
    # the convex optimum is no worse than the best grid point (grid step 0.01, 0.005)
    assert rep.optimal_norm <= grid.min() + 1e-6
    assert rep.optimal_norm == pytest.approx(
        hand_norm(M, np.array(rep.optimal_Mbar)).max(), abs=1e-6
    )


def _cli(*args: str, cwd: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "symtdc.cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_printed_agsm_fails_tdc_passes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = _cli("tde", "check", "--set", "Mbar=1,0.9", "--time", "1", "--json", cwd=str(tmp_path))
    assert bad.returncode == 3, bad.stderr
    data = json.loads(bad.stdout)
    assert not data["holds"] and data["worst"]["norm"] > 2.0
    assert data["scale_range"][1] == pytest.approx(0.586, abs=2e-3)
    good = _cli("tde", "check", "--controller", "tdc", "--time", "1", "--no-optimise",
                "--json", "out/l2.json", cwd=str(tmp_path))  # fmt: skip
    assert good.returncode == 0, good.stderr
    assert json.loads((tmp_path / "out" / "l2.json").read_text())["holds"]


def test_cli_bad_input_is_exit_2(tmp_path) -> None:  # type: ignore[no-untyped-def]
    for args in (["--set", "Mbar=1"], ["--set", "Mbar=1,-1"], ["--set", "KP=1,1"],
                 ["--q-max", "1,2,3"], ["--samples", "0"]):  # fmt: skip
        r = _cli("tde", "check", *args, cwd=str(tmp_path))
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and r.stderr.startswith("symtdc: error:")


def test_simulate_require_tde_refuses(tmp_path) -> None:  # type: ignore[no-untyped-def]
    r = _cli("simulate", "--controller", "agsm", "--set", "Mbar=1,0.9", "--time", "0.1",
             "--require-tde", "--quiet", cwd=str(tmp_path))  # fmt: skip
    assert r.returncode == 3 and "Lemma 2 FAILS" in r.stderr
    ok = _cli("simulate", "--time", "0.05", "--require-tde", "--quiet", cwd=str(tmp_path))
    assert ok.returncode == 0, ok.stderr


def test_cli_on_a_urdf_model_against_pinocchio(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Every model works: a URDF arm with a prismatic and a continuous joint, the worst
    norm recomputed from Pinocchio's CRBA inertia at the reported configuration."""
    pin = pytest.importorskip("pinocchio")
    from symtdc.models.urdf import load_pinocchio

    from urdf_support import ARM4, pin_q

    r = _cli("tde", "check", "--model", f"urdf:{ARM4}", "--no-optimise", "--time", "2",
             "--json", cwd=str(tmp_path))  # fmt: skip
    assert r.returncode in (0, 3), r.stderr
    data = json.loads(r.stdout)
    pm = load_pinocchio(ARM4)
    pdata = pm.createData()
    for region in ("box", "trajectory"):
        q = np.array(data[region]["q"])
        M = pin.crba(pm, pdata, pin_q(pm, q))
        M = np.triu(M) + np.triu(M, 1).T  # CRBA fills the upper triangle
        X = np.eye(q.size) - np.linalg.solve(M, np.diag(data["Mbar"]))
        # the same matrix from two implementations of the dynamics: agree to rounding
        assert np.linalg.norm(X, 2) == pytest.approx(data[region]["norm"], rel=1e-9)
