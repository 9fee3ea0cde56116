"""Gains files of format 2 carry their loop and their certificates (issue 20, point 1):
every producer writes the scenario, every consumer takes it as its defaults, an explicit
change is named in one line and re-checked; format-1 files still read; duplicate keys,
binary files, files marked infeasible and malformed format-2 files are refused."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from codegen_support import require_host_gcc

from symtdc.cli.main import main
from symtdc.controllers import default_gains
from symtdc.experiment import Experiment
from symtdc.gains_io import FORMAT_V1, GainsFileError, gains_document, read_gains, write_gains
from symtdc.options import options_of
from symtdc.scenario import CLASSES, scenario_changes, scenario_options, with_scenario
from symtdc.simulation import IntegratorOptions, SimSettings

VF = ["--controller", "velocity-free"]


def _metrics(path):
    return json.loads(path.read_text())["metrics"]


def _err_lines(capsys) -> list[str]:
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def sim_file(tmp_path_factory):
    """``simulate --controller velocity-free --measurement difference --time 0.2
    --save-gains g.json``, and the metrics of that run."""
    d = tmp_path_factory.mktemp("sim")
    argv = ["simulate", *VF, "--measurement", "difference", "--time", "0.2", "--quiet"]
    assert main([*argv, "--save-gains", str(d / "g.json"), "--json", str(d / "a.json")]) == 0
    return d / "g.json", _metrics(d / "a.json")


def test_the_scenario_keys_are_the_declared_options():
    """Every option of the experiment is in the scenario or marked out of it; the keys
    come from the declaration, so a new option is recorded with no second table."""
    keys = set(scenario_options())
    for cls in CLASSES:
        for f, opt in options_of(cls):
            name = (
                {"name": "integrator"}.get(f.name, f.name) if cls is IntegratorOptions else f.name
            )
            assert (name in keys) is (opt.scenario and name != "controller"), name
    assert {
        "measurement",
        "h",
        "delay_steps",
        "velocity",
        "encoder_counts",
        "noise_std",
        "observer_f",
        "observer_substeps",
        "reference",
        "time",
        "model",
        "robot",
    } <= keys
    assert not keys & {"compiled", "jit", "log_every", "gains", "observer_gains", "controller"}


def test_simulate_writes_the_loop_and_a_rerun_takes_it(sim_file, tmp_path, capsys):
    path, first = sim_file
    doc = json.loads(path.read_text())
    assert doc["format"] == "symtdc-gains/2"
    scen = doc["scenario"]
    assert scen["measurement"] == "difference" and scen["time"] == 0.2
    assert scen["velocity"] == "observer" and scen["reference"] == "sin(2*pi*t)"
    loop = doc["certificates"]["closed_loop"]
    assert loop["stable"] and loop["stable_for"] == 0.2 and loop["diverged_at"] is None
    np.testing.assert_array_equal(loop["e_abs_max"], first["e_abs_max"])
    # no option: the file's controller, measurement and horizon, the same metrics
    capsys.readouterr()
    assert (
        main(["simulate", "--gains", str(path), "--quiet", "--json", str(tmp_path / "b.json")]) == 0
    )
    assert _err_lines(capsys) == []  # nothing changed, nothing to say
    again = json.loads((tmp_path / "b.json").read_text())
    assert again["samples"] == 200 and again["metrics"] == first
    # the preset with the default (ideal) sensing gives other metrics: the file is read
    assert (
        main(["simulate", *VF, "--time", "0.2", "--quiet", "--json", str(tmp_path / "c.json")]) == 0
    )
    assert not np.allclose(
        _metrics(tmp_path / "c.json")["e_abs_max"], first["e_abs_max"], rtol=1e-6
    )


def test_an_explicit_change_is_named_in_one_line(sim_file, tmp_path, capsys):
    path, _ = sim_file
    capsys.readouterr()
    argv = ["simulate", "--gains", str(path), "--measurement", "ideal", "--quiet"]
    assert main([*argv, "--json", str(tmp_path / "i.json")]) == 0
    assert _err_lines(capsys) == [
        f"symtdc: note: {path}: certified with measurement=difference; this run uses ideal"
    ]
    # the change is made: the run is the ideal one of the same gains and horizon
    assert (
        main(["simulate", *VF, "--time", "0.2", "--quiet", "--json", str(tmp_path / "r.json")]) == 0
    )
    assert _metrics(tmp_path / "i.json") == _metrics(tmp_path / "r.json")
    # several changes, and a gain that --set changes, on one line
    assert (
        main(["simulate", "--gains", str(path), "--step", "0.002", "--set", "k1=0.5", "--quiet"])
        == 0
    )
    (line,) = _err_lines(capsys)
    assert line.endswith("with h=0.001, k1=0.0001; this run uses h=0.002, k1=0.5")


def test_scenario_changes_is_the_library_call(sim_file):
    path, _ = sim_file
    gf = read_gains(path)
    exp = with_scenario(Experiment(), gf, given=set())
    assert (
        exp.controller == "velocity-free"
        and exp.measurement == "difference"
        and exp.settings.time == 0.2
    )
    assert scenario_changes(gf, exp) == []
    given = with_scenario(
        Experiment(measurement="ideal", delay_steps=2), gf, {"measurement", "delay_steps"}
    )
    assert scenario_changes(gf, given) == ["measurement", "delay_steps"]


def test_sweep_takes_the_file_loop(sim_file, tmp_path):
    path, first = sim_file
    out = tmp_path / "sw"
    assert (
        main(["sweep", "--gains", str(path), "--grid", "beta=20", "--out", str(out), "--quiet"])
        == 0
    )
    head, row = (line.split(",") for line in (out / "sweep.csv").read_text().splitlines()[:2])
    swept = [float(row[head.index(f"e_abs_max_{i}")]) for i in (1, 2)]
    np.testing.assert_allclose(swept, first["e_abs_max"], rtol=1e-9)


def test_tde_check_takes_the_file_model_and_horizon(tmp_path, capsys):
    g = tmp_path / "l.json"
    loop = ["--time", "0.1", "--reference", "0.5*sin(3*t)", "--set", "m=1.2,1.0"]
    argv = ["simulate", "--controller", "tdc", *loop, "--set", "Mbar=0.3,0.2"]
    assert main([*argv, "--quiet", "--save-gains", str(g)]) == 0
    assert json.loads(g.read_text())["scenario"]["sets"] == {"m": [1.2, 1.0]}
    capsys.readouterr()
    assert main(["tde", "check", "--gains", str(g), "--no-optimise", "--json", "-"]) == 0
    rep = json.loads(capsys.readouterr().out)
    explicit = ["tde", "check", *loop, "--set", "Mbar=0.3,0.2", "--no-optimise", "--json", "-"]
    assert main(explicit) == 0
    assert json.loads(capsys.readouterr().out) == rep
    assert main(["tde", "check", *loop, "--no-optimise", "--json", "-"]) == 0  # preset Mbar
    assert json.loads(capsys.readouterr().out)["worst"] != rep["worst"]


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("design")
    argv = ["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--time", "0.5"]
    assert main([*argv, "--save-gains", str(d / "d.json")]) == 0
    return d / "d.json"


def test_lmi_design_records_the_five_conditions_with_their_margins(design_file):
    doc = json.loads(design_file.read_text())
    scen, cert = doc["scenario"], doc["certificates"]["lemma1"]
    assert scen == {
        "velocity": "observer",
        "reference": "sin(2*pi*t)",
        "time": 0.5,
        "observer_f": "paper",
        "links": 2,
        "h": 0.001,
        "observer_substeps": 1,
    }
    assert cert["holds"] and sorted(cert["conditions"]) == ["1", "2", "3", "4", "5"]
    assert cert["sampling"] == {"h": 0.001, "substeps": 1}
    obs = {k: e["value"] for k, e in doc["observer"].items()}
    # condition 2's margin is min_i (l1_i - t_i), from the file's own gains
    want = min(a - b for a, b in zip(obs["L1"], obs["T"], strict=True))
    assert cert["conditions"]["2"]["margin"] == pytest.approx(want, rel=1e-12)
    assert cert["conditions"]["3"]["margin"] >= 0.01 - 1e-9  # eta = k1 - R >= eta_min


def test_lmi_check_takes_the_file_h_and_a_changed_h_is_named(design_file, tmp_path, capsys):
    g2 = tmp_path / "h2.json"
    assert (
        main(
            [
                "simulate",
                "--gains",
                str(design_file),
                "--step",
                "0.002",
                "--time",
                "0.02",
                "--quiet",
                "--save-gains",
                str(g2),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["lmi", "check", "--gains", str(g2), "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["sampled_data"]["sampling"]["h"] == 0.002
    assert main(["lmi", "check", "--gains", str(design_file), "--h", "0.002", "--json", "-"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["sampled_data"]["sampling"]["h"] == 0.002
    assert (
        out.err.strip()
        == f"symtdc: note: {design_file}: certified with h=0.001; this run uses 0.002"
    )


def test_simulate_rechecks_the_certificates_of_a_changed_loop(design_file, tmp_path, capsys):
    saved = tmp_path / "s.json"
    argv = ["simulate", "--gains", str(design_file), "--step", "0.002", "--time", "0.02", "--quiet"]
    assert main([*argv, "--save-gains", str(saved)]) == 0
    err = _err_lines(capsys)
    assert err[0].endswith("certified with time=0.5, h=0.001; this run uses time=0.02, h=0.002")
    assert err[1].startswith("symtdc: re-checked for this run: Lemma 1 with the sampled-data")
    cert = json.loads(saved.read_text())["certificates"]["lemma1"]
    assert cert["sampling"]["h"] == 0.002  # the re-check, not the file's claim
    # the same loop as the file's: its certificates are kept, nothing is re-checked
    same = tmp_path / "same.json"
    assert (
        main(
            [
                "simulate",
                "--gains",
                str(design_file),
                "--quiet",
                "--save-gains",
                str(same),
                "--time",
                "0.5",
            ]
        )
        == 0
    )
    assert _err_lines(capsys) == []
    kept = json.loads(same.read_text())["certificates"]
    assert kept["lemma1"] == json.loads(design_file.read_text())["certificates"]["lemma1"]


def test_a_diverged_run_is_recorded_as_such(tmp_path):
    g = tmp_path / "dv.json"
    argv = [
        "simulate",
        *VF,
        "--set",
        "T=10,10",
        "--set",
        "L1=2500,2500",
        "--set",
        "L2=1000,1000",
        "--set",
        "k1=0.3",
        "--time",
        "0.5",
        "--measurement",
        "difference",
    ]
    assert main([*argv, "--quiet", "--save-gains", str(g), "--json", str(tmp_path / "r.json")]) == 1
    loop = json.loads(g.read_text())["certificates"]["closed_loop"]
    run = json.loads((tmp_path / "r.json").read_text())
    assert not loop["stable"] and loop["diverged_at"] == run["diverged_at"] == loop["stable_for"]
    assert 0 < loop["diverged_at"] < 0.5


@pytest.mark.toolchain
def test_codegen_exports_the_file_measurement(sim_file, tmp_path, capsys):
    require_host_gcc()
    path, _ = sim_file
    ideal = tmp_path / "ideal.json"
    assert (
        main(
            [
                "simulate",
                "--gains",
                str(path),
                "--measurement",
                "ideal",
                "--quiet",
                "--save-gains",
                str(ideal),
            ]
        )
        == 0
    )
    for g, want in ((path, "difference"), (ideal, "ideal")):
        out = tmp_path / want
        # the preset observer gains fail Lemma 1: the gate would refuse them
        assert main(["codegen", "--gains", str(g), "--out", str(out), "--allow-uncertified"]) == 0
        assert json.loads((out / "velocity_free.json").read_text())["measurement"] == want
    capsys.readouterr()
    assert (
        main(
            [
                "codegen",
                "--gains",
                str(path),
                "--measurement",
                "ideal",
                "--out",
                str(tmp_path / "x"),
                "--allow-uncertified",
            ]
        )
        == 0
    )
    assert "certified with measurement=difference; this run uses ideal" in capsys.readouterr().err


def test_a_format_1_file_reads_as_before(tmp_path, capsys):
    gains = default_gains("velocity-free", 2)
    doc = gains_document("velocity-free", gains.from_p(gains.pack() * 1.5))
    for key in ("scenario", "certificates"):
        doc.pop(key, None)
    v1 = tmp_path / "v1.json"
    v1.write_text(json.dumps({**doc, "format": FORMAT_V1}))
    gf = read_gains(v1)
    assert gf.format == FORMAT_V1 and gf.scenario is None
    capsys.readouterr()
    base = ["simulate", *VF, "--time", "0.1", "--quiet"]
    assert main([*base, "--gains", str(v1), "--json", str(tmp_path / "a.json")]) == 0
    assert _err_lines(capsys) == []
    sets = [
        a
        for k, v in gains.from_p(gains.pack() * 1.5).values().items()
        for a in ("--set", f"{k}=" + ",".join(repr(float(x)) for x in np.atleast_1d(v)))
    ]
    assert main([*base, *sets, "--json", str(tmp_path / "b.json")]) == 0
    assert _metrics(tmp_path / "a.json") == _metrics(tmp_path / "b.json")
    # format 1 has no scenario: a v1 file that carries one is refused
    v1.write_text(json.dumps({**doc, "format": FORMAT_V1, "scenario": {}}))
    with pytest.raises(GainsFileError, match="scenario: unknown key"):
        read_gains(v1)


def _consumers(path: str) -> list[list[str]]:
    return [
        ["simulate", "--gains", path, "--time", "0.1", "--quiet"],
        ["sweep", "--gains", path, "--grid", "beta=20", "--out", "sw", "--quiet"],
        ["lmi", "check", "--gains", path],
        ["lmi", "design", "--gains", path],
        ["tde", "check", "--gains", path],
        ["codegen", "--gains", path, "--out", "cg"],
        ["tune", "--gains", path, "--out", "tn", "--quiet"],
    ]


def test_a_duplicate_key_is_refused_naming_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = json.dumps(gains_document("velocity-free", default_gains("velocity-free", 2)))
    bad = tmp_path / "dup.json"
    bad.write_text(text.replace('"k1": {', '"k1": {"value": 9.0, "unit": "rad/s"}, "k1": {'))
    for argv in _consumers(str(bad)):
        assert main(argv) == 2, argv
        (line,) = _err_lines(capsys)
        assert (
            line == f"symtdc: error: {bad}: k1: duplicate key (an object names it twice; "
            "which value is meant is unknown)"
        ), argv


def test_a_binary_file_is_one_line_exit_2_everywhere(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "g.bin"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    for argv in _consumers(str(bad)):
        assert main(argv) == 2, argv
        (line,) = _err_lines(capsys)
        assert "is not a text file (byte 0 is not UTF-8)" in line and str(bad) in line, argv
        assert "observer gains only" not in line


def _infeasible(tmp_path):
    path = tmp_path / "inf.json"
    write_gains(
        path,
        "tdc",
        default_gains("tdc", 2),
        {"written_by": "symtdc tune"},
        scenario={"time": 0.1},
        infeasible="no feasible candidate: violates lemma2",
    )
    return path


def test_an_infeasible_file_is_refused_unless_allowed(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = _infeasible(tmp_path)
    for argv in _consumers(str(path)):
        if argv[0] in ("lmi", "tde"):
            continue  # checks decide about the file: see below
        assert main(argv) == 3, argv
        (line,) = _err_lines(capsys)
        assert line == (
            f"symtdc: refusing: {path}: marked infeasible by symtdc tune (no feasible "
            "candidate: violates lemma2); pass --allow-uncertified to use these gains anyway"
        ), argv
    assert main(["simulate", "--gains", str(path), "--quiet", "--allow-uncertified"]) == 0
    assert "using it (--allow-uncertified)" in capsys.readouterr().err
    assert main(["tde", "check", "--gains", str(path), "--no-optimise"]) in (0, 3)
    assert "marked infeasible by symtdc tune" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:No artists with labels")  # an empty plot (issue 21, pt 8)
def test_an_infeasible_tune_marks_its_file(tmp_path, capsys):
    out = tmp_path / "t"
    argv = [
        "tune",
        "--controller",
        "tdc",
        "--time",
        "0.1",
        "--generations",
        "1",
        "--popsize",
        "2",
        "--tau-limit",
        "1e-3",
        "--backend",
        "serial",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 3
    doc = json.loads((out / "gains.json").read_text())
    assert doc["infeasible"].startswith("no feasible candidate") and doc["scenario"]["time"] == 0.1
    capsys.readouterr()
    assert main(["simulate", "--gains", str(out / "gains.json"), "--quiet"]) == 3


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda d: d["scenario"].update(measurement="encoder"), "scenario.measurement"),
        (lambda d: d["scenario"].update(horizon=2.0), "scenario"),
        (lambda d: d["scenario"].update(time="long"), "scenario.time"),
        (lambda d: d["scenario"].update(q0=[]), "scenario.q0"),
        (lambda d: d["scenario"].update(compiled=True), "scenario"),
        (lambda d: d["certificates"]["lemma1"].pop("conditions"), "certificates.lemma1"),
        (
            lambda d: d["certificates"]["lemma1"]["conditions"].update(
                {"6": {"holds": True, "margin": 1}}
            ),
            "certificates.lemma1.conditions",
        ),
        (lambda d: d["certificates"].update(lemma3={}), "certificates"),
        (
            lambda d: d["certificates"]["closed_loop"].update(stable="yes"),
            "certificates.closed_loop.stable",
        ),
        (lambda d: d.update(infeasible=""), "infeasible"),
        (lambda d: d.update(format="symtdc-gains/3"), "format"),
    ],
)
def test_the_schema_refuses_a_malformed_format_2_file(edit, key, tmp_path):
    conditions = {str(i): {"holds": True, "margin": 1.0} for i in range(1, 6)}
    doc = gains_document(
        "velocity-free",
        default_gains("velocity-free", 2),
        scenario={"measurement": "ideal", "time": 1.0},
        certificates={
            "lemma1": {"holds": True, "lipschitz": 0.0, "conditions": conditions},
            "closed_loop": {"time": 1.0, "stable": True},
        },
    )
    good = tmp_path / "good.json"
    good.write_text(json.dumps(doc))
    assert read_gains(good).certificates["lemma1"]["holds"]
    edit(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(GainsFileError) as err:
        read_gains(bad)
    assert str(err.value).startswith(f"{bad}: {key}") and "\n" not in str(err.value)


def test_the_writer_refuses_what_the_reader_would(tmp_path):
    with pytest.raises(GainsFileError, match=r"scenario\.delay_steps"):
        write_gains(
            tmp_path / "g.json", "tdc", default_gains("tdc", 2), scenario={"delay_steps": 1.5}
        )
    assert not (tmp_path / "g.json").exists()


def test_settings_keys_round_trip_through_the_file(tmp_path):
    exp = Experiment.from_fields(
        controller="tdc",
        time=0.3,
        h=0.002,
        substeps=2,
        encoder_counts=4096,
        noise_std=1e-4,
        seed=3,
        q0=(0.1, -0.2),
        sets={"m": (1.5, 2.0)},
    )
    res = exp.resolve()
    from symtdc.scenario import scenario_of

    path = write_gains(tmp_path / "g.json", "tdc", res.gains, scenario=scenario_of(exp, res))
    back = with_scenario(Experiment(), read_gains(path), given=set())
    assert back.settings == dataclasses.replace(
        SimSettings(),
        time=0.3,
        h=0.002,
        integrator=IntegratorOptions(substeps=2),
        encoder_counts=4096,
        noise_std=1e-4,
        seed=3,
        q0=(0.1, -0.2),
    )
    assert dict(back.sets) == {"m": (1.5, 2.0)}
    assert scenario_changes(read_gains(path), back) == []


def test_tune_takes_the_file_loop_and_writes_it_back(sim_file, tmp_path):
    """``tune --gains`` tunes on the file's loop (difference sensing, 0.2 s) with no
    option, and its gains.json records that loop and the final checks' Lemma 1."""
    path, _ = sim_file
    out = tmp_path / "t"
    argv = ["tune", "--gains", str(path), "--generations", "1", "--popsize", "2"]
    assert main([*argv, "--backend", "serial", "--out", str(out), "--quiet"]) in (0, 3)
    doc = json.loads((out / "gains.json").read_text())
    assert doc["controller"] == "velocity-free"
    assert doc["scenario"]["measurement"] == "difference" and doc["scenario"]["time"] == 0.2
    spec = json.loads((out / "tune.json").read_text())["spec"]["experiment"]
    assert spec["measurement"] == "difference" and spec["time"] == 0.2
    final = json.loads((out / "final_check.json").read_text())
    lemma1 = doc["certificates"]["lemma1"]
    assert lemma1["holds"] == final["lmi_check"]["holds"]
    assert sorted(lemma1["conditions"]) == ["1", "2", "3", "4", "5"]


def test_a_model_source_the_user_names_replaces_the_file_one():
    doc = gains_document("tdc", default_gains("tdc", 3), scenario={"model": "lagrange", "links": 3})
    gf = dataclasses.replace(read_gains_doc(doc), scenario=doc["scenario"])
    assert with_scenario(Experiment(), gf, set()).model == "lagrange"
    mine = with_scenario(Experiment(robot="ur5"), gf, {"robot"})
    assert mine.robot == "ur5" and mine.model == "printed" and mine.links == 2
    robot = dataclasses.replace(gf, scenario={"robot": "ur5", "model": "printed"})
    assert with_scenario(Experiment(), robot, set()).robot == "ur5"
    assert with_scenario(Experiment(model="lagrange"), robot, {"model"}).robot is None


def read_gains_doc(doc):
    """A GainsFile of ``doc`` without a file (the reader's checks still run)."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "g.json"
        p.write_text(json.dumps(doc))
        return read_gains(p)


def test_tde_check_sampling_options_are_not_the_run(sim_file, capsys):
    """tde check's --step and --seed sample the check; they are not the run's h and seed,
    so they change nothing of the file's loop."""
    path, _ = sim_file
    capsys.readouterr()
    argv = ["tde", "check", "--gains", str(path), "--step", "0.002", "--seed", "4"]
    assert main([*argv, "--no-optimise"]) == 0
    assert _err_lines(capsys) == []
