"""The release gate of ``symtdc codegen`` (``symtdc.codegen.gate``), the verdicts of
``--verify`` and ``--pil`` on a diverged loop, and ``tune``'s default sensing and final
check: the loop that ships is the loop that was checked (issue 20, points 3 and 5)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from codegen_support import require_host_gcc, require_qemu

from symtdc.cli.main import main
from symtdc.codegen.gate import release_gate
from symtdc.controllers import CONTROLLER_NAMES, controller_spec
from symtdc.errors import DivergenceError
from symtdc.experiment import Experiment

#: observer gains that fail the sampled-data condition at h = 1 ms (issue 20)
BAD = {"T": [10.0, 10.0], "L1": [2500.0, 2500.0], "L2": [1000.0, 1000.0], "k1": [0.3]}
BAD_SETS = [a for k, v in BAD.items() for a in ("--set", f"{k}={','.join(map(str, v))}")]
H = 1e-3


def _vf(**kw):  # type: ignore[no-untyped-def]
    return Experiment.from_fields(controller="velocity-free", measurement="difference", **kw)


def test_gate_names_condition_5_and_the_divergence(gcc):  # type: ignore[no-untyped-def]
    """rho = 1.49 is |1 - h (l1 - t)|, the explicit Euler factor of the l1 - t mode; the
    gate's compiled loop diverges when the CasADi simulation of the same experiment does."""
    exp = _vf(sets=BAD)
    gate = release_gate(exp)
    assert not gate.passed
    rho = abs(1 - H * (BAD["L1"][0] - BAD["T"][0]))
    assert f"{rho:.3g}" == "1.49"
    lemma1 = [f for f in gate.failures if f.startswith("Lemma 1")]
    assert len(lemma1) == 1 and lemma1[0].startswith(
        f"Lemma 1 condition 5 (sampled-data) fails: rho(Phi) = {rho:.3g} >= 1"
    )
    with pytest.raises(DivergenceError) as exc:
        exp.run()  # CasADi, not compiled: an independent run of the same loop
    loop = gate.check("closed loop")
    assert loop is not None and not loop.holds and loop.details["compiled"]
    assert loop.details["diverged_at"] == pytest.approx(exc.value.time, abs=H / 2)
    assert f"host closed loop diverged at t = {exc.value.time:.6g} s" in gate.failures
    assert gate.check("Lemma 2").holds  # type: ignore[union-attr]
    assert gate.scenario["measurement"] == "difference"


def test_gate_passes_on_the_certified_velocity_free_export(gcc, tmp_path, monkeypatch):  # type: ignore[no-untyped-def]
    """The gains of ``lmi design`` on the export's sensing (encoders only): every check
    holds, and the gate's loop is the one ``simulate --measurement difference`` runs."""
    monkeypatch.chdir(tmp_path)
    assert main(["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--save-gains",
                 "g.json"]) == 0  # fmt: skip
    exp = Experiment(
        controller="velocity-free",
        gains="g.json",
        measurement=controller_spec("velocity-free").measurement,
    )
    gate = release_gate(exp)
    assert gate.passed, gate.failures
    assert [c.name for c in gate.checks] == ["closed loop", "Lemma 1", "Lemma 2"]
    sim = exp.run()  # CasADi
    np.testing.assert_allclose(
        gate.check("closed loop").details["e_abs_max"],  # type: ignore[union-attr]
        sim.metrics["e_abs_max"],
        rtol=1e-9,
    )
    assert gate.as_dict()["scenario"]["measurement"] == "difference"


def test_the_paper_observer_is_refused_on_condition_3_alone(gcc):  # type: ignore[no-untyped-def]
    """The default velocity-free export (the paper's gains, k1 = 1e-4): its loop is
    stable, Lemma 2 holds, and Lemma 1 fails condition 3 only (docs/lmi.md)."""
    gate = release_gate(_vf())
    assert gate.check("closed loop").holds and gate.check("Lemma 2").holds  # type: ignore[union-attr]
    assert len(gate.failures) == 1
    assert gate.failures[0].startswith("Lemma 1 condition 3 (k1 - R = eta > 0) fails")


@pytest.mark.toolchain
def test_codegen_refuses_exit_3_and_writes_nothing(tmp_path, capsys):  # type: ignore[no-untyped-def]
    require_host_gcc()
    out, js = tmp_path / "rel" / "vf", tmp_path / "s.json"
    rc = main(["codegen", "--controller", "velocity-free", *BAD_SETS, "--real", "float",
               "--out", str(out), "--json", str(js)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 3
    assert "condition 5 (sampled-data) fails: rho(Phi) = 1.49" in err
    assert "host closed loop diverged at t = 0.033 s" in err
    assert "nothing written" in err and not out.exists()
    gate = json.loads(js.read_text())["gate"]
    assert not gate["passed"] and gate["checks"]["closed loop"]["diverged_at"] == 0.033


@pytest.mark.toolchain
def test_certified_export_records_the_gate_in_the_manifest(tmp_path, capsys):  # type: ignore[no-untyped-def]
    require_host_gcc()
    out = tmp_path / "tdc"
    assert main(["codegen", "--controller", "tdc", "--out", str(out)]) == 0
    assert "release gate" in capsys.readouterr().out
    release = json.loads((out / "tdc.json").read_text())["release"]
    assert release["certified"] and not release["allow_uncertified"]
    gate = release["gate"]
    assert gate["passed"] and gate["not_applicable"] == ["Lemma 1"]
    assert gate["checks"]["closed loop"]["diverged_at"] is None
    assert gate["checks"]["Lemma 2"]["worst_norm"] < 1
    assert gate["scenario"]["measurement"] == "ideal" and gate["scenario"]["time"] == 10.0
    assert "UNCERTIFIED" not in (out / "README.md").read_text()


@pytest.mark.toolchain
def test_allow_uncertified_writes_it_marked_and_verify_fails_on_the_divergence(tmp_path, capsys):  # type: ignore[no-untyped-def]
    require_host_gcc()
    out = tmp_path / "vf"
    rc = main(["codegen", "--controller", "velocity-free", *BAD_SETS, "--real", "float",
               "--out", str(out), "--verify", "--samples", "100",
               "--allow-uncertified"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "verify: the host closed loop of the recording diverged at t = 0.033 s" in err
    release = json.loads((out / "velocity_free.json").read_text())["release"]
    assert not release["certified"] and release["allow_uncertified"]
    assert any("condition 5" in f for f in release["gate"]["failures"])
    assert "**UNCERTIFIED export**" in (out / "README.md").read_text()


@pytest.mark.toolchain
def test_pil_fails_on_a_loop_that_diverged_on_both_sides(tmp_path, capsys):  # type: ignore[no-untyped-def]
    """The issue's command with --allow-uncertified: the MCU faithfully reproduces the
    host's divergence, which is a failure, not a pass."""
    require_qemu()
    rc = main(["codegen", "--controller", "velocity-free", *BAD_SETS, "--real", "float",
               "--target", "cortex-m4f", "--pil", "--pil-time", "0.1", "--out",
               str(tmp_path / "vf"), "--allow-uncertified"])  # fmt: skip
    cap = capsys.readouterr()
    assert rc == 3, cap.out
    assert (
        "PIL: the MCU loop diverged at t = 0.033 s, the host simulation diverged at "
        "t = 0.033 s" in cap.err
    )
    assert "PIL FAILED" in cap.out


def _pil_result(mcu_status, mcu_samples, sim_diverged, sim_samples, e_mcu, e_sim):  # type: ignore[no-untyped-def]
    from symtdc.codegen.pil import PilResult, PilRun, SimulationMetrics, pil_tolerance

    e_mcu, e_sim = np.asarray(e_mcu, float), np.asarray(e_sim, float)
    run = PilRun(mcu_samples, mcu_status, e_mcu, e_mcu, {"K": "x"})
    sim = SimulationMetrics(e_sim, e_sim, sim_samples, sim_diverged)
    return PilResult(run, run, None, sim, pil_tolerance(e_sim), True, h=1e-3)


def test_pil_verdict_names_the_side_that_diverged_and_the_tolerance():  # type: ignore[no-untyped-def]
    ok = _pil_result(0, 500, False, 500, [0.1, 0.2], [0.1, 0.2])
    assert ok.passed and ok.failure is None and ok.within_tolerance
    mcu_only = _pil_result(2, 120, False, 500, [0.1, 0.2], [0.1, 0.2])
    assert not mcu_only.passed
    assert mcu_only.failure == (
        "PIL: the MCU loop diverged at t = 0.12 s, the host simulation stayed bounded"
    )
    host_only = _pil_result(0, 500, True, 77, [0.1, 0.2], [0.1, 0.2])
    assert host_only.failure == (
        "PIL: the MCU loop stayed bounded, the host simulation diverged at t = 0.077 s"
    )
    assert host_only.diverged_at == {"mcu": None, "simulation": pytest.approx(0.077)}
    # tolerance 1e-3 |e| + 1e-5: 0.2 -> 2.1e-4; a deviation of 3e-4 on joint 2 fails
    far = _pil_result(0, 500, False, 500, [0.1, 0.2003], [0.1, 0.2])
    assert not far.passed and far.failure.startswith("PIL: joint 2 e_abs_max 0.2003")  # type: ignore[union-attr]
    near = _pil_result(0, 500, False, 500, [0.1, 0.2002], [0.1, 0.2])
    assert near.passed


def _parsed(argv):  # type: ignore[no-untyped-def]
    from symtdc.cli.main import _parser

    return _parser(argv).parse_args(argv)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_tune_defaults_to_the_sensing_codegen_exports(name):  # type: ignore[no-untyped-def]
    """One declaration (the table's ``measurement`` column) gives both defaults."""
    from symtdc.cli.args import experiment_and_file
    from symtdc.cli.codegen import _experiment
    from symtdc.cli.tune import export_sensing_args

    tuned = experiment_and_file(export_sensing_args(_parsed(["tune", "--controller", name])))[0]
    exported = _experiment(_parsed(["codegen", "--controller", name, "--out", "x"]))
    assert tuned.measurement == exported.measurement == controller_spec(name).measurement
    assert tuned.resolve().velocity == exported.resolve().velocity
    explicit = _parsed(["tune", "--controller", name, "--measurement", "ideal"])
    assert experiment_and_file(export_sensing_args(explicit))[0].measurement == "ideal"
    if name == "velocity-free":
        assert tuned.measurement == "difference"  # encoders only, the paper's point


def test_tune_final_check_is_the_release_gate(gcc):  # type: ignore[no-untyped-def]
    from symtdc.codegen.gate import final_check

    exp = _vf(time=0.2)
    res = exp.resolve()
    bad = res.gains.replace(**{k: (v if len(v) > 1 else v[0]) for k, v in BAD.items()})
    out = final_check(exp, res, bad)
    gate = release_gate(exp, res, gains=bad)
    assert out["gate"]["failures"] == gate.failures and not out["gate"]["passed"]
    assert out["closed_loop"]["diverged_at"] == pytest.approx(0.033)
    assert not out["lmi_check"]["holds"] and out["tde_check"]["holds"]


@pytest.mark.slow
def test_tune_runs_on_the_export_sensing_and_ends_with_the_gate(tmp_path, monkeypatch, capsys):  # type: ignore[no-untyped-def]
    """``tune`` without --measurement tunes velocity-free on encoders only (what codegen
    exports), its final_check.json is the gate on that loop, and it exits 0 only when
    the tuned gains are feasible and pass the gate."""
    require_host_gcc()
    monkeypatch.chdir(tmp_path)
    rc = main(["tune", "--controller", "velocity-free", "--time", "0.2", "--generations", "1",
               "--popsize", "2", "--backend", "serial", "--out", "t", "--quiet"])  # fmt: skip
    out = capsys.readouterr().out
    spec = json.loads((tmp_path / "t" / "tune.json").read_text())
    checks = json.loads((tmp_path / "t" / "final_check.json").read_text())
    assert checks["gate"]["scenario"]["measurement"] == "difference"
    assert checks["gate"]["scenario"]["velocity"] == "observer"
    assert spec["spec"]["experiment"]["measurement"] == controller_spec("velocity-free").measurement
    assert {"closed_loop", "lmi_check", "tde_check"} <= set(checks)
    assert "final check, release gate" in out
    assert rc == (0 if spec["result"]["feasible"] and checks["gate"]["passed"] else 3)
