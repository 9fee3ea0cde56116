"""``symtdc codegen --robot``: C for n = 6 and 7, proven on the host (double and float),
replayed bit-exactly on the emulated Cortex-M4F, and a float PIL with the Panda's RK4
plant on the board too."""

from __future__ import annotations

import json

import pytest
from codegen_support import require_host_gcc, require_qemu

from symtdc.cli.main import main

pytest.importorskip("pinocchio")


@pytest.mark.toolchain
def test_panda_double_verify_on_the_host(tmp_path, capsys):
    require_host_gcc()
    js = tmp_path / "d.json"
    rc = main(["codegen", "--robot", "panda", "--controller", "velocity-free", "--out",
               str(tmp_path / "d"), "--verify", "--samples", "200", "--json", str(js),
               "--allow-uncertified"])  # fmt: skip
    assert rc == 0, capsys.readouterr().out
    summary = json.loads(js.read_text())
    assert summary["verify"]["ok"]
    assert summary["export"]["layouts"]["tau"][0]["rows"] == 7


@pytest.mark.toolchain
def test_ur5_float_verify_and_replay_on_the_m4f(tmp_path, capsys):
    require_host_gcc()
    require_qemu()
    js = tmp_path / "f.json"
    rc = main(["codegen", "--robot", "ur5", "--controller", "tdc", "--real", "float",
               "--target", "cortex-m4f", "--out", str(tmp_path / "f"), "--verify",
               "--samples", "100", "--json", str(js)])  # fmt: skip
    assert rc == 0, capsys.readouterr().out
    summary = json.loads(js.read_text())
    assert summary["verify"]["ok"] and summary["replay"]["identical"]
    assert summary["cortex_m4f"]["double_symbols"] == []


@pytest.mark.slow
@pytest.mark.toolchain
def test_panda_float_pil_on_the_m4f(tmp_path, capsys):
    """The whole Panda loop on the emulated board: controller and RK4 plant in float."""
    require_host_gcc()
    require_qemu()
    js = tmp_path / "pil.json"
    rc = main(["codegen", "--robot", "panda", "--controller", "velocity-free", "--real",
               "float", "--target", "cortex-m4f", "--out", str(tmp_path / "pil"), "--pil",
               "--pil-time", "0.3", "--json", str(js), "--allow-uncertified"])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0, text
    pil = json.loads(js.read_text())["pil"]
    assert pil["passed"] and pil["mcu_matches_host_build"]
