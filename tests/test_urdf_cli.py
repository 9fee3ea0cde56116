"""What a user types with URDF models: --robot NAME and --model urdf:PATH on simulate,
sweep, model check, lmi and codegen, from another folder; the one-line error without
the robots extra."""

from __future__ import annotations

import json
import shutil
import sys
from importlib import metadata

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.controllers import CONTROLLER_NAMES

from urdf_support import ARM4, PAPER_2LINK

pytest.importorskip("pinocchio")


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_simulate_robot_reports_lemma2(elsewhere, capsys):
    assert main(["simulate", "--robot", "ur5", "--time", "0.2", "--quiet", "--json", "r.json"]) == 0
    out = capsys.readouterr().out
    assert "Lemma 2 on the reference" in out and "holds" in out
    data = json.loads((elsewhere / "r.json").read_text())
    assert len(data["metrics"]["e_abs_max"]) == 6


def test_simulate_urdf_relative_path(elsewhere, capsys):
    shutil.copy(ARM4, elsewhere / "arm4.urdf")
    assert main(["simulate", "--model", "urdf:arm4.urdf", "--time", "0.2", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "joint 4" in out and "Lemma 2" in out


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_every_controller_tracks_the_panda(controller, capsys):
    """All five controllers on the Panda's scenario, 2 s: bounded, errors below 0.1 rad."""
    assert main(["simulate", "--robot", "panda", "--controller", controller, "--time", "2",
                 "--quiet"]) == 0  # fmt: skip
    rows = {ln.split()[0]: ln.split()[1:] for ln in capsys.readouterr().out.splitlines()}
    assert max(float(x) for x in rows["e_abs_max"]) < 0.1


def test_model_check_robot_and_urdf(elsewhere, capsys):
    assert main(["model", "check", "--robot", "panda", "--samples", "32", "--strict"]) == 0
    assert main(["model", "check", "--model", f"urdf:{PAPER_2LINK}", "--against", "lagrange",
                 "--set", "g=9.8", "--samples", "32", "--strict"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "differ from 'lagrange': none" in out
    # the file's own gravity (9.81) against the paper's 9.8: G differs, and --strict says so
    assert main(["model", "check", "--model", f"urdf:{PAPER_2LINK}", "--against", "lagrange",
                 "--samples", "16", "--strict"]) == 3  # fmt: skip
    assert "G1" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "--robot", "ur5", "--model", "lagrange"], "give one of them"),
        (["simulate", "--model", "urdf:missing.urdf"], "no such file"),
        (["simulate", "--robot", "ur5", "--set", "m=1,1"], "unknown name 'm'"),
        (["simulate", "--robot", "ur5", "--set", "payload_c=1,2"], "expected 3 values"),
        (
            ["simulate", "--robot", "ur5", "--observer-f", "model", "--velocity", "observer"],
            "observer F 'model'",
        ),
        (["model", "check", "--robot", "ur5", "--links", "3"], "has its own 6 joints"),
    ],
)
def test_bad_input_is_one_line(argv, needle, elsewhere, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_robot_without_the_extra_says_what_to_install(monkeypatch, capsys):
    from symtdc.models import _load_file_model

    _load_file_model.cache_clear()
    monkeypatch.setitem(sys.modules, "pinocchio", None)
    assert main(["simulate", "--robot", "panda"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'symtdc[robots]'" in err and err.count("\n") == 1
    _load_file_model.cache_clear()


def test_robot_without_robot_data_says_what_to_install(monkeypatch, capsys):
    from symtdc.models import _load_file_model

    _load_file_model.cache_clear()
    real = metadata.distribution

    def missing(name):
        if name == "example-robot-data":
            raise metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(metadata, "distribution", missing)
    assert main(["model", "check", "--robot", "ur5"]) == 2
    err = capsys.readouterr().err
    assert "example-robot-data" in err and "symtdc[robots]" in err
    _load_file_model.cache_clear()


def test_sweep_monte_carlo_payload_and_friction(elsewhere, capsys):
    spec = {
        "runs": 3,
        "seed": 1,
        "parameters": {
            "payload": {"dist": "uniform", "low": 0.0, "high": 1.0},
            "Fv": {"scale": "uniform", "low": 0.5, "high": 2.0},
            "Fc_1": {"dist": "uniform", "low": 0.0, "high": 0.5},
            "payload_c": {"dist": "normal", "mean": 0.0, "std": 0.01},
        },
    }
    (elsewhere / "mc.json").write_text(json.dumps(spec))
    argv = ["sweep", "--robot", "ur5", "--time", "0.2", "--monte-carlo", "mc.json",
            "--out", "mc", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    text = (elsewhere / "mc" / "sweep.csv").read_text().splitlines()
    assert len(text) == 4 and "payload_c_3" in text[0]
    assert all(",ok," in row for row in text[1:])


@pytest.mark.parametrize("n", [6, 7])
def test_lmi_check_and_design_for_robot_sizes(n, elsewhere, capsys):
    assert main(["lmi", "check", "--links", str(n)]) in (0, 3)
    assert main(["lmi", "design", "--links", str(n), "--json", "obs.json"]) == 0
    gains = json.loads((elsewhere / "obs.json").read_text())["gains"]
    assert len(gains["T"]) == n


def test_simulate_robot_reports_three_certificates(elsewhere, capsys):
    """velocity-free on the double pendulum's scenario: Lemma 2, Lemma 1 (five
    conditions) and the sampled TDE loop, all holding with the scenario's gains; with the
    paper's observer gains Lemma 1 fails and the line says so."""
    argv = ["simulate", "--robot", "double_pendulum", "--controller", "velocity-free",
            "--measurement", "difference", "--time", "0.1", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    lines = {ln.split(":")[0].split(" (")[0]: ln for ln in out.splitlines() if ":" in ln}
    assert lines["Lemma 2 on the reference"].endswith("holds")
    assert lines["Lemma 1 for the observer"].endswith("holds")
    assert lines["sampled TDE loop"].endswith("holds")
    assert "(observer/difference)" in lines["sampled TDE loop"]
    assert main([*argv, "--set", "T=0.01,0.1", "--set", "k1=1e-4"]) == 0
    out = capsys.readouterr().out
    assert "Lemma 1 for the observer" in out
    assert "FAILS (conditions" in out


@pytest.mark.parametrize("name", ["double_pendulum"])
def test_lmi_and_tde_check_robot_default_scenario(name, elsewhere, capsys):
    """Done-when of issue 20: both checks exit 0 on the robot's default scenario."""
    assert main(["lmi", "check", "--robot", name]) == 0
    out = capsys.readouterr().out
    assert "Lemma 1 with the sampled-data condition holds" in out and "Cbar = 0" in out
    assert main(["tde", "check", "--robot", name]) == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda", "ur5", "ur10", "z1"])
def test_lmi_and_tde_check_every_robot(name, elsewhere, capsys):
    assert main(["lmi", "check", "--robot", name]) == 0
    assert main(["tde", "check", "--robot", name]) == 0


def test_lmi_robot_bad_input_is_one_line(elsewhere, capsys):
    assert main(["lmi", "check", "--robot", "panda", "--F", "model"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "planar arms" in err[0]
    assert main(["lmi", "check", "--robot", "panda", "--model", f"urdf:{ARM4}"]) == 2
    assert "give one of them" in capsys.readouterr().err
    assert main(["lmi", "lipschitz", "--model", f"urdf:{ARM4}"]) == 2
    assert "planar arms" in capsys.readouterr().err


@pytest.mark.slow
def test_lmi_design_urdf_model(elsewhere, capsys):
    """--model urdf:PATH: n from the file, its scenario's gains as the start, and the
    designed gains pass (n = 4, a size the robot table does not hold: designed here)."""
    shutil.copy(ARM4, elsewhere / "arm4.urdf")
    assert main(["lmi", "design", "--model", "urdf:arm4.urdf", "--json", "d.json"]) == 0
    gains = json.loads((elsewhere / "d.json").read_text())["gains"]
    assert len(gains["T"]) == 4


def test_lmi_design_robot_reproduces_the_scenario(elsewhere, capsys):
    """``lmi design --robot`` designs from the preset, as the scenario's observer gains
    were: it gives the table's gains (rtol 1e-3: their 4 digits; k1 rounded up), keeps the
    scenario's law gains in the file, and names the robot in the command that runs them."""
    from symtdc.models.urdf.robots import ROBOTS

    assert main(["lmi", "design", "--robot", "double_pendulum", "--save-gains", "g.json"]) == 0
    assert "next: symtdc simulate --controller velocity-free --robot double_pendulum" in (
        capsys.readouterr().out
    )
    data = json.loads((elsewhere / "g.json").read_text())
    r = ROBOTS["double_pendulum"]
    for k, x in r.observer.items():
        got = data["observer"][k]["value"]
        if k == "k1":  # the table rounds k1 up to 1e-4
            assert 0 <= x - got < 1e-4
        else:
            np.testing.assert_allclose(got, x, rtol=1e-3)
    assert data["gains"]["Mbar"]["value"] == list(r.Mbar)
    assert main(["simulate", "--robot", "double_pendulum", "--controller", "velocity-free",
                 "--gains", "g.json", "--time", "0.2", "--quiet"]) == 0  # fmt: skip
