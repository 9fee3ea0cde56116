"""The MuJoCo plant (``--plant mujoco``, docs/mujoco.md).

The plant is checked against symtdc's own model, an independent implementation of the
same URDF (Pinocchio's tree, symtdc's recursive algorithms): M(q) and G(q) entry by
entry, whole closed-loop runs (the agreement of docs/mujoco.md), and the unmodeled
dynamics against the symtdc plant given the same damping or payload as parameters
(TDC does not read theta, so its torques change only through the plant).
"""

from __future__ import annotations

import builtins
import csv
import json
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")  # the CI installs the extra (conftest: no skips in CI)

from symtdc.cli.main import main  # noqa: E402
from symtdc.errors import DivergenceError, ParameterError, UnknownNameError  # noqa: E402
from symtdc.experiment import Experiment  # noqa: E402
from symtdc.simulation.mujoco_experiment import plant_source  # noqa: E402
from symtdc.simulation.mujoco_run import plant_for  # noqa: E402
from symtdc.simulation.plant import PlantOptions  # noqa: E402

pytest.importorskip("pinocchio")

#: the paper's arm as a URDF of point masses (zero rotational inertia)
POINT_MASSES = Path(__file__).parent / "data" / "paper_2link.urdf"


def _plant(exp: Experiment):
    res = exp.resolve()
    _ctrl, model, res = exp.build(res)
    return (
        model,
        res,
        plant_for(plant_source(res, exp.plant.mjcf), res.params.values, exp.plant, res.settings),
    )


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_mass_matrix_and_gravity_equal_symtdc_model(robot):
    # fixed fingers, inertias from the file, gravity: M and G at random states, to
    # rounding; with armature the diagonal of M grows by exactly that much
    exp = Experiment(robot=robot, plant=PlantOptions(name="mujoco", unmodeled={"armature": (0.1,)}))
    model, res, plant = _plant(exp)
    nominal = _plant(Experiment.from_fields(robot=robot, plant="mujoco"))[2]
    th = res.params.pack()
    rng = np.random.default_rng(3)
    n = model.n
    for _ in range(10):
        q = rng.uniform(-2, 2, n)
        for pl, extra in ((nominal, 0.0), (plant, 0.1)):
            pl.reset(q, np.zeros(n))
            Mj = np.zeros((pl.model.nv, pl.model.nv))
            mujoco.mj_fullM(pl.model, pl.data, Mj)
            Mj = Mj[np.ix_(pl.vadr, pl.vadr)]
            Ms = np.asarray(model.M(q, th))
            scale = np.abs(Ms).max()
            assert np.abs(Mj - Ms - extra * np.eye(n)).max() <= 1e-12 * scale
            G = np.asarray(model.G(q, th)).ravel()
            assert np.abs(pl.data.qfrc_bias[pl.vadr] - G).max() <= 1e-12 * np.abs(G).max()


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["panda", "ur5"])
@pytest.mark.parametrize("controller", ["tdc", "velocity-free"])
def test_agreement_with_symtdc_plant(robot, controller):
    # docs/mujoco.md, "Agreement": RK4 at symtdc's substeps, same e_abs_max to 1e-9
    base = dict(robot=robot, controller=controller, time=2.0)
    own = Experiment.from_fields(**base).run()
    mj = Experiment.from_fields(**base, plant="mujoco").run()
    a, b = np.array(own.metrics["e_abs_max"]), np.array(mj.metrics["e_abs_max"])
    assert a.min() > 1e-6  # the runs track with errors to compare, not zeros
    assert np.abs(a - b).max() <= 1e-9
    assert np.abs(own["q"] - mj["q"]).max() <= 1e-9
    assert mj.settings["plant"]["name"] == "mujoco"


def test_unmodeled_damping_and_payload_are_the_plant_parameters_they_stand_for():
    # MuJoCo with damping 1 and a 2 kg payload at the TCP equals symtdc's plant with
    # Fv = 0.003 + 1 and payload_m = 2 (the controller is the same: tdc reads no theta);
    # a payload of theta with its own centre of mass and inertia lands on the same body
    base = dict(robot="panda", time=0.3)
    own = Experiment.from_fields(**base, sets={"payload_m": (2.0,), "Fv": (1.003,) * 7}).run()
    um = {"payload": (2.0,), "damping": (1.0,)}
    mj = Experiment.from_fields(**base, plant=PlantOptions(name="mujoco", unmodeled=um)).run()
    assert np.abs(own["q"] - mj["q"]).max() <= 1e-12
    sets = {
        "payload_m": (2.0,),
        "payload_c": (0.01, 0.02, 0.03),
        "payload_I": (0.01, 0.02, 0.015, 0.001, 0.002, 0.003),
    }
    own = Experiment.from_fields(**base, sets=sets).run()
    mj = Experiment.from_fields(**base, sets=sets, plant="mujoco").run()
    assert np.abs(own["q"] - mj["q"]).max() <= 1e-12
    nominal = Experiment.from_fields(**base, plant="mujoco").run()
    assert np.abs(nominal["q"] - mj["q"]).max() > 1e-4  # the payload changes the run


def test_frictionloss_is_dry_friction_in_the_plant():
    exp = Experiment(
        robot="ur5",
        plant=PlantOptions(
            name="mujoco", unmodeled={"frictionloss": (0.5, 0.4, 0.3, 0.2, 0.1, 0.05)}
        ),
    )
    _, _, plant = _plant(exp)
    assert plant.model.dof_frictionloss[plant.vadr].tolist() == [0.5, 0.4, 0.3, 0.2, 0.1, 0.05]
    r = Experiment.from_fields(robot="ur5", time=0.2, plant=exp.plant).run()
    r0 = Experiment.from_fields(robot="ur5", time=0.2, plant="mujoco").run()
    assert np.abs(r["q"] - r0["q"]).max() > 1e-6


def test_divergence_is_found_at_the_same_sample_as_on_symtdc_plant(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's warnings are muted: no MUJOCO_LOG.TXT here
    base = dict(robot="ur5", time=1.0, sets={"Mbar": (3.0,) * 6})
    times = []
    for plant in ("symtdc", "mujoco"):
        with pytest.raises(DivergenceError) as info:
            Experiment.from_fields(**base, plant=plant).run()
        times.append(info.value.time)
        assert info.value.result.t.size == round(info.value.time / 1e-3)
    assert times[0] == times[1]
    assert list(tmp_path.iterdir()) == []


def test_sweep_rows_equal_single_runs(tmp_path):
    # each case's unmodeled damping and gains reach its run (one compiled controller
    # serves the batch: its gains are set per case); unmodeled_* refused on symtdc's plant
    from symtdc.sweep import run_sweep
    from symtdc.sweep.spec import grid_cases, monte_carlo_cases

    base = Experiment.from_fields(robot="panda", time=0.1, plant="mujoco")
    grid = {"unmodeled_damping": [0.0, 2.0], "KP": [400.0, 150.0]}
    cases = grid_cases(grid, ["KP", "KD", "Mbar"], 7)
    out = run_sweep(base, cases, tmp_path / "sw", backend="serial", progress=False)
    with open(out.table) as fh:
        rows = list(csv.DictReader(fh))
    seen = set()
    for row, case in zip(rows, cases, strict=True):
        d, kp = case.changes["unmodeled_damping"], case.changes["KP"]
        single = Experiment.from_fields(
            robot="panda", time=0.1, sets={"KP": (kp,) * 7},
            plant=PlantOptions(name="mujoco", unmodeled={"damping": (d,)}),
        ).run()  # fmt: skip
        assert float(row["e_abs_max_7"]) == single.metrics["e_abs_max"][6]
        seen.add(row["e_abs_max_7"])
    assert len(seen) == 4  # four different runs
    with pytest.raises(ParameterError, match="--plant mujoco only"):
        run_sweep(
            Experiment.from_fields(robot="panda", time=0.1), cases, tmp_path / "no", progress=False
        )
    spec = {"runs": 5, "seed": 1, "parameters": {
        "unmodeled_payload": {"dist": "uniform", "low": 0.0, "high": 2.0},
        "unmodeled_armature_7": {"dist": "uniform", "low": 0.0, "high": 0.1},
    }}  # fmt: skip
    spec["parameters"]["unmodeled_damping"] = {"dist": "uniform", "low": 0.0, "high": 1.0}
    drawn = monte_carlo_cases(spec, {}, ["KP", "KD", "Mbar"], 7)
    assert all(0 <= c.changes["unmodeled_payload"] <= 2 for c in drawn)
    from symtdc.sweep.runner import run_batch

    rows = run_batch(base, drawn[:2])  # a per-joint draw is one value per joint
    assert [r.status for r in rows] == ["ok", "ok"]
    assert rows[0].metrics["e_abs_max"] != rows[1].metrics["e_abs_max"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--robot", "panda", "--unmodeled", "damping=1"], "--plant mujoco only"),
        (["--robot", "panda", "--plant", "mujoco", "--unmodeled", "dampin=1"], "unknown name"),
        (["--robot", "panda", "--plant", "mujoco", "--unmodeled", "damping=1,2"], "1 or 7 values"),
        (["--robot", "panda", "--plant", "mujoco", "--unmodeled", "payload=-1"], ">= 0"),
        (["--plant", "mujoco"], "needs a URDF model"),
        (["--robot", "panda", "--plant", "mujoco", "--mujoco-timestep", "0.0003"], "whole number"),
        (
            ["--robot", "panda", "--plant", "mujoco", "--unmodeled", "payload@nobody=1"],
            "no MuJoCo body",
        ),
        (["--robot", "panda", "--plant", "mujoco", "--mjcf", "nofile.xml"], "no such file"),
        (["--robot", "panda", "--plant", "mujoco", "--compiled"], "drop them"),
        (["--model", f"urdf:{POINT_MASSES}", "--plant", "mujoco"], "point-mass"),
        (
            ["--robot", "panda", "--plant", "mujoco", "--integrator", "cvodes"],
            "symtdc's plant only",
        ),
    ],
)
def test_bad_plant_input_is_one_line_and_exit_2(argv, needle, capsys):
    assert main(["simulate", "--time", "0.01", "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_without_the_extra_plant_mujoco_names_the_install_command(monkeypatch, capsys):
    real = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    assert main(["simulate", "--robot", "panda", "--plant", "mujoco", "--quiet"]) == 2
    assert "pip install 'symtdc[mujoco]'" in capsys.readouterr().err


def test_mjcf_plant_and_outputs(tmp_path, capsys):
    # an MJCF written by MuJoCo from the URDF runs as --mjcf, to the same result
    from symtdc.models.urdf.robots import robot_urdf
    from symtdc.simulation.mujoco_plant import urdf_text

    path = tmp_path / "ur5.xml"
    path.write_text(mujoco.MjSpec.from_string(urdf_text(robot_urdf("ur5"), False)).to_xml())
    js = tmp_path / "r.json"
    args = ["simulate", "--robot", "ur5", "--time", "0.2", "--quiet", "--plant", "mujoco"]
    assert main([*args, "--json", str(tmp_path / "a.json")]) == 0
    assert main([*args, "--mjcf", str(path), "--json", str(js)]) == 0
    a = json.loads((tmp_path / "a.json").read_text())["metrics"]["e_abs_max"]
    b = json.loads(js.read_text())
    assert b["settings"]["plant"]["mjcf"] == str(path)
    # MuJoCo writes the MJCF's numbers with fewer digits than the URDF's: not bit-equal
    diff = np.abs(np.array(a) - b["metrics"]["e_abs_max"])
    assert 0 < diff.max() <= 1e-6 * np.max(a)
    with pytest.raises((ParameterError, UnknownNameError)):
        PlantOptions(name="mujoco", unmodeled={"payload": (1.0, 2.0)})


def test_contacts_integrator_and_timestep_options():
    # contacts: off by default (no geometry, contact flag off); --contacts keeps the
    # collision meshes. The integrator and timestep reach MuJoCo's options.
    flags = mujoco.mjtDisableBit
    _, _, off = _plant(Experiment.from_fields(robot="ur5", plant="mujoco"))
    assert off.model.ngeom == 0 and off.model.opt.disableflags & int(flags.mjDSBL_CONTACT)
    assert off.model.opt.integrator == int(mujoco.mjtIntegrator.mjINT_RK4)
    assert off.model.opt.timestep == 1e-3 / 4 and off.substeps == 4
    opts = PlantOptions(
        name="mujoco", contacts=True, mujoco_integrator="implicitfast", mujoco_timestep=1e-4
    )
    _, _, on = _plant(Experiment.from_fields(robot="ur5", plant=opts))
    assert on.model.ngeom > 0 and not on.model.opt.disableflags & int(flags.mjDSBL_CONTACT)
    assert on.model.opt.integrator == int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
    assert on.substeps == 10 and on.model.opt.timestep == 1e-4
    # another integrator is another plant, close to RK4's over a short run
    a = Experiment.from_fields(robot="ur5", time=0.2, plant="mujoco").run()
    b = Experiment.from_fields(
        robot="ur5", time=0.2, plant=PlantOptions(name="mujoco", mujoco_integrator="euler")
    ).run()
    diff = np.abs(a["q"] - b["q"]).max()
    assert 0 < diff < 1e-3


def test_a_refused_compiled_step_stops_the_run_as_a_divergence():
    # the compiled controller refuses a non-finite sample (RealtimeStepError); the loop
    # records that sample with a non-finite torque and the run diverges there
    from symtdc.simulation.mujoco_run import simulate_mujoco

    exp = Experiment.from_fields(robot="ur5", time=0.05, plant="mujoco")
    _model, res, plant = _plant(exp)
    ctrl = exp.build(res)[0]

    class Refuses:
        state = np.zeros(ctrl.z_layout.size)

        def __init__(self):
            self.calls = 0

        def reset(self):
            self.calls = 0

        def step(self, y, r):
            self.calls += 1
            if self.calls == 7:
                raise FloatingPointError("refused")
            return np.zeros(ctrl.n)

    with pytest.raises(DivergenceError) as info:
        simulate_mujoco(
            ctrl, Refuses(), plant, res.settings, res.reference, {"model": {"name": "x"}}
        )
    assert info.value.time == pytest.approx(6e-3)
    assert info.value.result.t.size == 6


def test_bench_mujoco_loop_runs_and_its_target_judges_the_paired_ratio():
    from symtdc.benchmark.mujoco_loop import mujoco_loop
    from symtdc.benchmark.targets import targets

    r = mujoco_loop(1, time_s=0.2)
    assert r["samples"] == 200 and r["mj_steps"] == 800
    assert r["loop_cpu_s"] > 0 and r["mj_step_cpu_s"] > 0
    assert r["loop_to_mj_step_cpu_paired"] == pytest.approx(r["loop_cpu_s"] / r["mj_step_cpu_s"])
    (row,) = targets({"mujoco_loop": {**r, "loop_to_mj_step_cpu_paired": 2.5}})
    assert not row.met and row.limit == 2.0 and "800 steps" in row.measured
    (row,) = targets({"mujoco_loop": {**r, "loop_to_mj_step_cpu_paired": 1.5}})
    assert row.met


@pytest.mark.slow
def test_study_unmodeled_writes_the_runs_it_reports(tmp_path):
    from symtdc.reproduction.unmodeled import PERTURBED, study_unmodeled

    files = study_unmodeled(tmp_path, time=0.1, controllers=("tdc", "pd-gravity"))
    assert [f.name for f in files] == ["unmodeled.csv", "unmodeled.md", "unmodeled.png"]
    with open(files[0]) as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["controller"], r["plant"]) for r in rows] == [
        ("tdc", "nominal"), ("tdc", "perturbed"), ("pd-gravity", "nominal"),
        ("pd-gravity", "perturbed"),
    ]  # fmt: skip
    single = Experiment.from_fields(
        robot="panda", controller="tdc", time=0.1,
        plant=PlantOptions(name="mujoco", unmodeled=PERTURBED),
    ).run()  # fmt: skip
    got = [float(rows[1][f"e_abs_max_{i + 1}"]) for i in range(7)]
    assert got == single.metrics["e_abs_max"]
    assert got != [float(rows[0][f"e_abs_max_{i + 1}"]) for i in range(7)]
    assert "| tdc | ratio |" in files[1].read_text()


def test_study_bad_input_exits_2_before_running(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    assert main(["study", "unmodeled", "--out", str(tmp_path / "f")]) == 2
    assert main(["study", "unmodeled", "--out", str(tmp_path / "o"), "--time", "0.0001"]) == 2
    assert main(["study", "unmodeled", "--out", str(tmp_path / "o"), "--time", "-1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all(e.startswith("symtdc: error:") for e in err)
    assert not (tmp_path / "o" / "unmodeled.csv").exists()


def test_every_joint_kind_agrees_and_coulomb_friction_is_mujocos_own():
    # tests/data/arm4.urdf: unaligned revolute axes, a prismatic and a continuous joint,
    # a fixed joint with a rotated tool, products of inertia. Without Coulomb friction
    # the MuJoCo plant equals symtdc's to rounding; with the file's, MuJoCo's friction
    # loss (a constraint) is not symtdc's Fc sign(dq), and the runs differ
    arm4 = f"urdf:{Path(__file__).parent / 'data' / 'arm4.urdf'}"
    base = dict(model=arm4, controller="tdc", time=0.3)
    no_fc = {"Fc": (0.0,) * 4}
    own = Experiment.from_fields(**base, sets=no_fc).run()
    mj = Experiment.from_fields(**base, sets=no_fc, plant="mujoco").run()
    assert np.abs(own["q"] - mj["q"]).max() <= 1e-12
    own = Experiment.from_fields(**base).run()
    mj = Experiment.from_fields(**base, plant="mujoco").run()
    assert np.abs(own["q"] - mj["q"]).max() > 1e-6
