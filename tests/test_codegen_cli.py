"""``symtdc codegen``: the whole path from the command line, and a clear error for each
bad input and each missing tool, before any work."""

from __future__ import annotations

import json

import pytest
from codegen_support import require_host_gcc, require_qemu

from symtdc.cli.main import main


def test_help_lists_codegen(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "codegen" in capsys.readouterr().out


@pytest.mark.toolchain
def test_export_verify_replay_and_pil_from_the_command_line(tmp_path, capsys):
    require_qemu()
    require_host_gcc()
    out, js = tmp_path / "vf", tmp_path / "vf.json"
    rc = main(
        ["codegen", "--controller", "velocity-free", "--out", str(out), "--real", "float",
         "--target", "cortex-m4f", "--verify", "--pil", "--pil-time", "1", "--samples", "100",
         "--json", str(js)]
    )  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0, text
    for name in ("velocity_free.c", "velocity_free.h", "velocity_free_kernel.c", "README.md",
                 "velocity_free.mk", "velocity_free.json"):  # fmt: skip
        assert (out / name).is_file()
    summary = json.loads(js.read_text())
    assert summary["verify"]["ok"] and summary["replay"]["identical"]
    assert summary["pil"]["passed"] and summary["pil"]["mcu_matches_host_build"]
    assert summary["cortex_m4f"]["double_symbols"] == []
    assert "float purity (nm): ok" in text and "bit-identical" in text


@pytest.mark.toolchain
def test_report_from_the_command_line(tmp_path, capsys):
    require_qemu()
    require_host_gcc()
    md, js = tmp_path / "fp.md", tmp_path / "fp.json"
    rc = main(
        ["codegen", "report", "--controllers", "tdc", "--samples", "30", "--markdown", str(md),
         "--json", str(js), "--quiet"]
    )  # fmt: skip
    assert rc == 0
    rows = json.loads(js.read_text())["rows"]
    assert {(r["real"], r["gains"]) for r in rows} == {
        (real, gains) for real in ("float", "double") for gains in ("runtime", "baked")
    }
    for r in rows:
        assert r["replay_bit_exact"]
        assert (r["double_symbols"] == []) == (r["real"] == "float")
    table = md.read_text()
    assert table.count("| tdc |") == 4
    assert "| tdc |" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["codegen", "--out", "X"], "--controller and --out are required"),
        (["codegen", "--controller", "tdc", "--out", "X", "--samples", "0"], "--samples"),
        (["codegen", "--controller", "tdc", "--out", "X", "--math", "libm"], "--math"),
        (["codegen", "--controller", "tdc", "--out", "X", "--prefix", "a-b"], "prefix"),
        (["codegen", "report", "--controllers", "tdc,nope"], "nope"),
        (["codegen", "report", "--samples", "0"], "--samples"),
    ],
)
def test_bad_input_exits_2_with_a_message(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_out_that_is_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert main(["codegen", "--controller", "tdc", "--out", str(f)]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_unknown_controller_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["codegen", "--controller", "nope", "--out", "x"])
    assert exc.value.code == 2


@pytest.mark.parametrize(
    ("extra", "package"),
    [
        ([], "apt-get install gcc"),
        (["--target", "cortex-m4f"], "gcc-arm-none-eabi"),
        (["--pil"], "gcc"),
    ],
)
def test_missing_tool_names_the_debian_package(extra, package, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    out = tmp_path / "out"
    assert main(["codegen", "--controller", "tdc", "--out", str(out), *extra]) == 2
    assert package in capsys.readouterr().err
    assert not out.exists()  # refused before any work
