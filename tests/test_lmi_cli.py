"""symtdc lmi check | lipschitz | design: outputs and exit codes 0, 1, 2, 3."""

from __future__ import annotations

import json

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.gains_io import load_observer_gains

FEASIBLE = ["--set", "T=1,2", "--set", "L1=5,6", "--set", "L2=2,3", "--set", "chi=1e-6,1e-6",
            "--set", "k1=1e-3", "--set", "k2=1e-4", "--set", "k3=1e-4"]  # fmt: skip


def test_check_papers_gains_fails_condition3(capsys):
    assert main(["lmi", "check"]) == 3
    out = capsys.readouterr().out
    assert "Cbar = 0 for F = paper" in out and "does not depend on x2" in out
    assert "FAIL condition 3" in out and "ok   condition 1" in out


def test_check_json_to_stdout_has_certificate_solver_status_and_time(capsys):
    assert main(["lmi", "check", "--json"]) == 3
    d = json.loads(capsys.readouterr().out)
    assert {"P1", "P2", "sigma", "Lambda", "R", "eta"} <= set(d["certificate"])
    assert d["solver"] == "CLARABEL" and d["solves"][0]["status"] == "optimal"
    assert d["solve_time_s"] > 0 and d["failing"][0].startswith("condition 3: k1 - R = ")


def test_check_feasible_gains_exit_0(tmp_path, capsys):
    f = tmp_path / "r.json"
    assert main(["lmi", "check", *FEASIBLE, "--lipschitz", "0.3", "--json", str(f)]) == 0
    assert json.loads(f.read_text())["holds"] is True
    assert "Lemma 1 with the sampled-data condition holds" in capsys.readouterr().out


def test_check_with_the_model_lipschitz_bound(capsys):
    args = ["lmi", "check", "--F", "model", "--q-max", "1.2", "--dq-max", "7",
            "--samples", "1000", "--max-boxes", "20000", "--json"]  # fmt: skip
    assert main(args) == 3
    d = json.loads(capsys.readouterr().out)
    assert "guaranteed" in d["lipschitz_source"]
    assert [c["verdict"] for c in d["conditions"]][:4] == ["fails", "holds", "fails", "fails"]
    assert d["lipschitz"] == d["lipschitz_report"]["guaranteed"] > 30


def test_lipschitz_command(capsys):
    assert main(["lmi", "lipschitz", "--F", "tde"]) == 0
    assert "does not depend on x2" in capsys.readouterr().out
    assert main(["lmi", "lipschitz", "--q-max", "1", "--dq-max", "2", "--samples", "500",
                 "--max-boxes", "5000", "--json"]) == 0  # fmt: skip
    d = json.loads(capsys.readouterr().out)
    assert d["F"] == "model" and d["sampled_sup"] <= d["used"]


def test_design_writes_gains_that_check_and_load(tmp_path, capsys):
    f = tmp_path / "sub" / "design.json"
    assert main(["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--json", str(f)]) == 0
    out = capsys.readouterr().out
    assert "--set k1=" in out and "Lemma 1 with the sampled-data condition holds" in out
    d = json.loads(f.read_text())
    assert set(d["gains"]) == {"T", "L1", "L2", "chi", "k1", "k2", "k3", "gamma"}
    g = load_observer_gains(f)
    assert g.T == (10.0, 10.0)
    assert main(["lmi", "check", "--observer-gains", str(f)]) == 0


def test_design_with_no_solution_exits_3(capsys):
    assert main(["lmi", "design", "--set", "T=0.01,0.1"]) == 3  # the paper's T
    assert "no k1 works" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["lmi", "check", "--solver", "NOPE"], "solver"),
        (["lmi", "check", "--lipschitz", "-1"], "lipschitz"),
        (["lmi", "check", "--set", "k1=0"], "k1 > 0"),
        (["lmi", "check", "--set", "T=1"], "expected 2 values"),
        (["lmi", "check", "--set", "KP=1,1"], "unknown observer gain"),
        (["lmi", "check", "--set", "T=1,2", "--set", "T=1,2"], "given twice"),
        (["lmi", "check", "--links", "0"], "links"),
        (["lmi", "check", "--preset", "paper", "--links", "3"], "2 joints"),
        (["lmi", "check", "--observer-gains", "/nonexistent/x.json"], "cannot read"),
        (["lmi", "check", "--set", "gamma=1.5"], "gamma"),
        (["lmi", "lipschitz", "--q-max", "0"], "q_max"),
        (["lmi", "design", "--eta-min", "0"], "--eta-min: must be > 0"),
        (["lmi", "design", "--T", "1,-1"], "T"),
        (["lmi", "lipschitz", "--reference", "foo(t)"], "--reference: cannot parse"),
        (["lmi", "check", "--F", "model", "--time", "0"], "time"),
        (["lmi", "lipschitz", "--reference", "log(t)"], "not finite"),
    ],
)
def test_bad_input_exits_2(args, text, capsys):
    assert main(args) == 2
    assert text in capsys.readouterr().err


def test_gains_file_without_gains_exits_2(tmp_path, capsys):
    f = tmp_path / "x.json"
    f.write_text(json.dumps({"holds": True}))
    assert main(["lmi", "check", "--observer-gains", str(f)]) == 2
    assert "neither a gains file" in capsys.readouterr().err


def test_solver_failure_exits_1(monkeypatch, capsys):
    import cvxpy as cp

    def fail(self, *a, **k):
        raise cp.error.SolverError("simulated")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    # every solve fails: what the gains alone decide still decides. The paper's k1 is
    # below the analytic lower bound of R, so condition 3 fails whatever the solvers say
    assert main(["lmi", "check"]) == 3
    out = capsys.readouterr().out
    assert "FAIL condition 3" in out and "[analytic bound]" in out
    assert "??   condition 1" in out and "??   condition 5" in out
    assert "(undecided: condition 1, 4, 5)" in out
    assert "Try another solver" not in out  # cvxpy's advice: the check did try another
    # with k1 above that bound (0.21 for these k2, k3) nothing fails: undecided, exit 1
    assert main(["lmi", "check", "--set", "k1=1", "--set", "k2=0.001", "--set", "k3=0.001"]) == 1
    err = capsys.readouterr().err
    assert "solver failure: undecided: Lemma 1 with the sampled-data condition undecided" in err


def test_lipschitz_box_defaults_to_the_reference_and_an_explicit_box_wins(tmp_path, capsys):
    # q_d = 0.5 sin(t) on joint 1, cos(3 t) on joint 2: max |q_d| = 0.5, 1 and
    # max |dq_d| = 0.5, 3 (t = pi/2 and t = pi/6 lie on the 1 ms grid to within 1e-3 rad)
    common = ["lmi", "lipschitz", "--samples", "200", "--max-boxes", "200", "--json"]
    ref = ["--reference", "0.5*sin(t); cos(3*t)"]
    assert main([*common, *ref]) == 0
    box = json.loads(capsys.readouterr().out)["box"]
    np.testing.assert_allclose(box["q_max"], [1.2 * 0.5, 1.2 * 1.0], rtol=1e-6)
    np.testing.assert_allclose(box["dq_max"], [1.6 * 0.5, 1.6 * 3.0], rtol=1e-6)
    assert main([*common, *ref, "--dq-max", "2"]) == 0  # given: it wins, q still derived
    box = json.loads(capsys.readouterr().out)["box"]
    assert box["dq_max"] == [2.0, 2.0]
    np.testing.assert_allclose(box["q_max"], [0.6, 1.2], rtol=1e-6)
    assert main(["lmi", "check", "--F", "model", "--q-max", "1.2", "--dq-max", "7",
                 "--samples", "200", "--max-boxes", "200"]) == 3  # fmt: skip
    assert "over the box |q_i| <= 1.2 rad, |dq_i| <= 7 rad/s)" in capsys.readouterr().out
    # the default, as lmi design --F model and simulate --require-lmi take it
    assert main(["lmi", "check", "--F", "model", "--samples", "200", "--max-boxes", "200"]) == 3
    out = capsys.readouterr().out
    assert "|q_i| <= 1.2 rad, |dq_i| <= 10.05 rad/s; q and dq from --reference" in out
