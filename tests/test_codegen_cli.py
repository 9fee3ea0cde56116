"""``symtdc codegen``: the whole path from the command line, and a clear error for each
bad input and each missing tool, before any work."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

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
    """The paper's observer gains fail Lemma 1 (condition 3, docs/lmi.md), so the export
    needs --allow-uncertified and its manifest says so; its loop is stable."""
    require_qemu()
    require_host_gcc()
    out, js = tmp_path / "vf", tmp_path / "vf.json"
    rc = main(
        ["codegen", "--controller", "velocity-free", "--out", str(out), "--real", "float",
         "--target", "cortex-m4f", "--verify", "--pil", "--pil-time", "1", "--samples", "100",
         "--json", str(js), "--allow-uncertified"]
    )  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0, text
    release = json.loads((out / "velocity_free.json").read_text())["release"]
    assert not release["certified"] and release["allow_uncertified"]
    assert release["gate"]["checks"]["closed loop"]["holds"]
    assert [c["name"] for c in release["gate"]["checks"]["Lemma 1"]["conditions"]
            if not c["holds"]] == ["3"]  # fmt: skip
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
        (["codegen", "--out", "X"], "--controller (or --gains) and --out are required"),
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


def _symtdc(args: list[str], cwd) -> subprocess.CompletedProcess:
    """The installed command, as a user runs it, from ``cwd``."""
    exe = Path(sys.executable).with_name("symtdc")
    return subprocess.run(
        [str(exe), *args], cwd=cwd, capture_output=True, text=True, timeout=600, check=False
    )


@pytest.mark.toolchain
def test_default_host_target_with_a_relative_out_creates_its_folders(tmp_path):
    require_host_gcc()
    proc = _symtdc(
        ["codegen", "--controller", "tdc", "--out", "a/b/tdc", "--real", "float"], tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a/b/tdc/build/libtdc.so").is_file()


@pytest.mark.toolchain
@pytest.mark.slow
def test_cortex_m4f_with_a_relative_out_from_another_folder(tmp_path):
    require_qemu()
    args = ["codegen", "--controller", "tdc", "--out", "rel/tdc", "--real", "float",
            "--target", "cortex-m4f", "--verify", "--samples", "50", "--pil", "--pil-time",
            "0.2"]  # fmt: skip
    proc = _symtdc(args, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "rel/tdc/build-m4f/tdc_controller.o").is_file()
    assert "bit-identical" in proc.stdout and "passed" in proc.stdout


@pytest.mark.toolchain
@pytest.mark.slow
def test_double_pil_passes_on_tolerance_and_says_why_bytes_may_differ(tmp_path):
    require_qemu()
    args = ["codegen", "--controller", "tdc", "--real", "double", "--target", "cortex-m4f",
            "--pil", "--pil-time", "0.3", "--out", str(tmp_path / "abs"),
            "--json", "s.json"]  # fmt: skip
    proc = _symtdc(args, tmp_path)
    assert proc.returncode == 0, proc.stderr
    pil = json.loads((tmp_path / "s.json").read_text())["pil"]
    assert pil["passed"] and not pil["same_bytes_required"]
    assert "same bytes as the host build: yes" in proc.stdout or "not required" in proc.stdout


def test_a_failed_build_is_one_line_naming_the_step_and_the_file(tmp_path, monkeypatch, capsys):
    """A compiler error reaches stderr as one line with the file and the log."""
    require_host_gcc()
    from symtdc.codegen import flags

    monkeypatch.setattr(flags, "c_flags", lambda *a, **k: ["-DBROKEN", "-include", "nope.h"])
    rc = main(["codegen", "--controller", "tdc", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert rc == 1
    assert len(err.splitlines()) == 1, err
    assert "host gcc failed" in err and "libtdc.so" in err and "nope.h" in err
    assert "full output in" in err
