"""From certified gains to firmware: one gains file through lmi design, simulate, sweep,
lmi check and codegen, as a user types it, from another folder with relative paths."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from codegen_support import require_host_gcc, require_qemu

from symtdc.cli.main import main
from symtdc.controllers import default_gains
from symtdc.gains_io import read_gains

SYMTDC = Path(sys.executable).with_name("symtdc")


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(SYMTDC), *args], cwd=cwd, capture_output=True, text=True, timeout=900, check=False
    )


@pytest.fixture(scope="module")
def designed(tmp_path_factory) -> Path:
    """``lmi design --T 10,10 --eta-min 0.01 --save-gains g.json`` in a fresh folder."""
    folder = tmp_path_factory.mktemp("design")
    proc = _run(
        ["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--save-gains", "g.json"], folder
    )
    assert proc.returncode == 0, proc.stderr
    return folder / "g.json"


def test_design_writes_the_observer_it_certified_and_the_law_it_started_from(designed):
    doc = json.loads(designed.read_text())
    assert doc["controller"] == "velocity-free" and doc["joints"] == 2
    obs = {k: e["value"] for k, e in doc["observer"].items()}
    assert obs["T"] == [10.0, 10.0]
    assert obs["k1"] - 0.01 > 0 and min(obs["L1"]) > 10.0  # condition 2: l1 > t
    law = default_gains("velocity-free", 2).law
    assert {k: e["value"] for k, e in doc["gains"].items()} == law.as_dict()
    assert doc["provenance"]["lemma1_holds"] is True
    # the certificate holds for the file as read back: lmi check --gains, exit 0
    assert main(["lmi", "check", "--gains", str(designed)]) == 0
    assert main(["lmi", "check", "--observer-gains", str(designed)]) == 0


def test_simulate_runs_the_file_and_set_overrides_after_it(designed, tmp_path, capsys):
    out = tmp_path / "saved.json"
    base = ["simulate", "--controller", "velocity-free", "--time", "0.2", "--quiet"]
    assert main([*base, "--gains", str(designed), "--require-lmi"]) == 0
    assert main([*base, "--gains", str(designed), "--set", "k1=0.5", "--save-gains", str(out)]) == 0
    saved = read_gains(out).apply(default_gains("velocity-free", 2), "velocity-free")
    want = read_gains(designed).apply(default_gains("velocity-free", 2), "velocity-free")
    assert saved.observer.k1 == 0.5
    np.testing.assert_array_equal(saved.observer.L1, want.observer.L1)
    prov = json.loads(out.read_text())["provenance"]
    assert prov["started_from"]["sha256"] == hashlib.sha256(designed.read_bytes()).hexdigest()
    assert prov["sets"] == {"k1": [0.5]}


def test_the_sweep_base_case_takes_the_file(designed, tmp_path):
    """A one-case grid on the file's gains gives the metrics of simulate on the same file,
    and not those of the preset (so the file is read)."""
    metrics = {}
    for label, extra in (("file", ["--gains", str(designed)]), ("preset", [])):
        js = tmp_path / f"{label}.json"
        args = ["simulate", "--controller", "velocity-free", "--time", "0.3", "--quiet"]
        assert main([*args, *extra, "--json", str(js)]) == 0
        metrics[label] = json.loads(js.read_text())["metrics"]["e_abs_max"]
    out = tmp_path / "sweep"
    args = ["sweep", "--controller", "velocity-free", "--time", "0.3", "--gains", str(designed),
            "--grid", "beta=20", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    lines = (out / "sweep.csv").read_text().splitlines()
    head, row = lines[0].split(","), lines[1].split(",")
    swept = [float(row[head.index(f"e_abs_max_{i}")]) for i in (1, 2)]
    np.testing.assert_allclose(swept, metrics["file"], rtol=1e-9)
    assert not np.allclose(swept, metrics["preset"], rtol=1e-3)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--controller", "age", "--velocity", "observer"], "not 'age'"),
        (
            ["simulate", "--controller", "velocity-free", "--links", "3", "--model", "lagrange"],
            "gains for 2 joints, the arm has 3",
        ),
        (["codegen", "--controller", "tdc", "--out", "x"], "not 'tdc'"),
        (["lmi", "check", "--links", "3"], "--links is 3"),
    ],
)
def test_a_file_for_another_controller_or_arm_exits_2(
    designed, argv, message, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--gains", str(designed)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(designed) in err


def test_an_unknown_or_missing_entry_exits_2_naming_the_key(
    designed, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    doc = json.loads(designed.read_text())
    doc["observer"]["L3"] = doc["observer"].pop("L2")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    for argv in (
        ["simulate", "--controller", "velocity-free", "--gains", str(bad)],
        ["lmi", "check", "--gains", str(bad)],
        ["codegen", "--controller", "velocity-free", "--gains", str(bad), "--out", "x"],
    ):
        assert main(argv) == 2
        assert "observer.L3: unknown gain" in capsys.readouterr().err


@pytest.mark.toolchain
def test_codegen_params_default_returns_the_file_and_bake_gains_bakes_it(designed, tmp_path):
    """The host library's params_default is the file's gains in float; a baked export's
    step equals the runtime export's step run with those gains."""
    require_host_gcc()
    from symtdc.codegen.export import export_controller
    from symtdc.codegen.host import HostController
    from symtdc.codegen.options import ExportOptions
    from symtdc.experiment import Experiment

    proc = _run(["codegen", "--controller", "velocity-free", "--gains", str(designed), "--real",
                 "float", "--out", "rel/vf"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((tmp_path / "rel/vf/velocity_free.json").read_text())
    assert manifest["gains"]["sha256"] == hashlib.sha256(designed.read_bytes()).hexdigest()
    assert manifest["measurement"] == "difference"
    assert [f["name"] for f in manifest["layouts"]["y"]] == ["q"]
    file_gains = read_gains(designed).apply(default_gains("velocity-free", 2), "velocity-free")
    exp = Experiment(controller="velocity-free", gains=str(designed), measurement="difference")
    ctrl, _, _ = exp.build()
    runtime = HostController(export_controller(ctrl, tmp_path / "rt", ExportOptions(real="float")))
    np.testing.assert_array_equal(runtime.params_default(), file_gains.pack().astype(np.float32))
    lay = ctrl.p_layout
    p = runtime.params_default()
    for name in ("L1", "L2", "T", "k1"):
        np.testing.assert_array_equal(p[lay.slice(name)], np.float32(file_gains.values()[name]))
    baked = HostController(
        export_controller(ctrl, tmp_path / "bk", ExportOptions(real="float", bake_gains=True))
    )
    rng = np.random.default_rng(1)
    z, y, r = runtime.init(), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 6)
    for _ in range(5):
        a, b = runtime.step(z, y, r), baked.step(z, y, r, p_null=True)
        assert a.ok and b.ok
        np.testing.assert_allclose(b.tau, a.tau, rtol=1e-5, atol=1e-6)
        z = a.z


@pytest.mark.toolchain
@pytest.mark.slow
def test_the_whole_path_from_another_folder(tmp_path):
    """The issue's three commands, as typed, in a fresh folder: all exit 0."""
    require_qemu()
    for args in (
        ["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--save-gains", "g.json"],
        ["simulate", "--controller", "velocity-free", "--gains", "g.json", "--require-lmi"],
        [
            "codegen",
            "--controller",
            "velocity-free",
            "--gains",
            "g.json",
            "--real",
            "float",
            "--target",
            "cortex-m4f",
            "--verify",
            "--pil",
            "--out",
            "rel/vf",
        ],
    ):
        proc = _run(args, tmp_path)
        assert proc.returncode == 0, f"{args}: {proc.stderr}"
    text = proc.stdout
    assert "bit-identical" in text and "same bytes as the host build: yes" in text
    header = (tmp_path / "rel/vf/velocity_free.h").read_text()
    meas = header[header.index("} velocity_free_meas_fields") - 200 :]
    assert "velocity_free_real q[2];" in meas and "ddq_prev" not in header
