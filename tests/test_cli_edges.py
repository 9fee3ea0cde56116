"""Inputs that used to end in a traceback, a hang or a silent overwrite: each is now one
line and an exit code, decided before the heavy work (issue 12, items 8 and 12-18)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from symtdc import _validate as limits
from symtdc.cli.main import main
from symtdc.errors import ParameterError
from symtdc.experiment import Experiment


def _one_line(capsys, args, code, match):
    got = main(args)
    err = capsys.readouterr().err
    assert got == code, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and len(lines) == 1, err
    assert match in lines[0], lines[0]
    return lines[0]


# -- item 8: a full disk -------------------------------------------------------------------

FULL = "/dev/full"  # every write fails with ENOSPC


@pytest.mark.skipif(not Path(FULL).exists(), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--time", "0.05", "--quiet", "--csv", FULL],
        ["simulate", "--time", "0.05", "--quiet", "--json", FULL],
        ["lmi", "check", "--json", FULL],
        ["model", "check", "--samples", "4", "--json", FULL],
    ],
    ids=["simulate-csv", "simulate-json", "lmi-check", "model-check"],
)
def test_a_full_disk_is_one_line_and_exit_1(capsys, args):
    _one_line(capsys, args, 1, "cannot write /dev/full: No space left on device")


@pytest.mark.parametrize("flag", ["--csv", "--json"])
def test_a_failed_write_leaves_no_half_file_under_the_final_name(
    capsys, tmp_path, monkeypatch, flag
):
    import symtdc._outputs as atomic

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)  # the disk fills as the file is flushed
    target = tmp_path / "out" / "run.data"
    _one_line(capsys, ["simulate", "--time", "0.05", "--quiet", flag, str(target)], 1, "No space")
    assert not target.exists()
    assert list(target.parent.iterdir()) == []  # nor a temporary file beside it


# -- item 12: the delay line ---------------------------------------------------------------


def test_a_delay_longer_than_the_horizon_is_refused(capsys):
    args = ["simulate", "--delay-steps", "100000", "--time", "1", "--quiet"]
    _one_line(capsys, args, 2, "L = d h = 100 s is longer than the horizon 1 s")


def test_a_delay_line_above_the_limit_is_refused_and_the_limit_can_be_raised(capsys, monkeypatch):
    args = ["simulate", "--delay-steps", "600", "--time", "1", "--quiet"]
    _one_line(capsys, args, 2, "SYMTDC_MAX_DELAY_ENTRIES")
    monkeypatch.setenv("SYMTDC_MAX_DELAY_ENTRIES", "1200")
    Experiment.from_fields(delay_steps=600, time=1.0).resolve()  # 600 x 2 entries: now allowed


# -- item 13: links ------------------------------------------------------------------------


def test_an_arm_too_large_to_build_is_refused_at_once_naming_the_limit(capsys, monkeypatch):
    line = _one_line(
        capsys, ["simulate", "--links", "100", "--model", "lagrange", "--quiet"], 2, "links"
    )
    assert "SYMTDC_MAX_BUILD_S" in line and "n <= 73" in line
    # the estimate at the measurements of limits.build_seconds: 0.45 s at n = 12
    assert limits.build_seconds(12) == pytest.approx(0.45)
    assert limits.build_seconds(74) > 60 > limits.build_seconds(73)
    monkeypatch.setenv("SYMTDC_MAX_BUILD_S", "1e9")
    Experiment.from_fields(
        model="lagrange", links=100, time=0.01
    ).resolve()  # resolve builds nothing


# -- item 14: kept samples -----------------------------------------------------------------


def test_a_horizon_whose_samples_do_not_fit_is_refused_naming_the_log_every(capsys):
    line = _one_line(capsys, ["simulate", "--time", "1e6", "--quiet"], 2, "--log-every")
    # 1e9 samples x 8 B x (16 n + 1 = 33) x 2 against 2048 MB: log every 246th or more
    need = int(line.split("--log-every ")[1].split()[0])
    assert need == -(-(10**9 * 8 * 33 * 2) // (2048 * 2**20))
    Experiment.from_fields(time=1e6, log_every=need).check_kept()  # under the limit
    with pytest.raises(ParameterError, match="--log-every"):
        Experiment.from_fields(time=1e6, log_every=need - 1).check_kept()


def test_the_python_simulate_checks_kept_samples_too():
    from symtdc.simulation import SimSettings, simulate

    ctrl, model, res = Experiment.from_fields(time=0.01).build()
    with pytest.raises(ParameterError, match="--log-every"):
        simulate(ctrl, model, res.params, SimSettings(time=1e6), res.reference)


# -- item 16: references that are not finite over the horizon -------------------------------


@pytest.mark.parametrize(
    ("ref", "time", "at"),
    [
        ("log(t)", "1", "t = 0 s"), ("sqrt(t-1)", "2", "t = 0 s"),
        ("sqrt(0.5-t)", "1", "not finite at t = 0.5 s"),
        ("1/(t-0.5)", "1", "dq_d/dt = -1040.58 rad/s on joint 1 at t = 0.469 s"),
    ],
)  # fmt: skip
def test_a_reference_not_finite_over_the_horizon_is_bad_input(capsys, ref, time, at):
    # by hand: log 0 = -inf; sqrt of a negative number is NaN; the velocity of
    # sqrt(0.5 - t) is infinite at 0.5; that of 1/(t - 0.5), -1/(t - 0.5)^2, passes the
    # divergence limit 1000 rad/s first, at the sample t = 0.469 s (1/0.031^2 = 1040.58)
    _one_line(capsys, ["simulate", "--reference", ref, "--time", time, "--quiet"], 2, at)


def test_a_reference_finite_on_every_sample_is_accepted():
    Experiment.from_fields(reference="log(t+1)", time=1.0).resolve()


# -- item 17: outputs that would overwrite each other, empty folders, stale files -----------


def test_two_outputs_naming_one_file_are_refused(capsys, tmp_path):
    same = str(tmp_path / "out" / "same")
    args = ["simulate", "--time", "0.05", "--quiet", "--csv", same, "--json", same]
    _one_line(capsys, args, 2, "--csv and --json both name")
    assert not Path(same).exists()


@pytest.mark.parametrize("command", ["paper", "sweep", "bench"])
def test_an_empty_out_folder_is_refused(capsys, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    extra = ["--grid", "KP_1=100"] if command == "sweep" else []
    with pytest.raises(SystemExit) as err:
        main([command, "--out", "", *extra])
    assert err.value.code == 2
    assert "expected a folder, got an empty path" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def short_paper(tmp_path_factory):
    """``paper --time 0.001`` into a folder an earlier --sensitivity --noise run left."""
    from symtdc.reproduction.paper import OPTIONAL_FILES

    out = tmp_path_factory.mktemp("paper")
    stale = [name for names in OPTIONAL_FILES.values() for name in names]
    for name in stale:
        (out / name).write_text("from an earlier run\n")
    code = main(["paper", "--time", "0.001", "--out", str(out), "--quiet"])
    return out, code, stale


def test_paper_with_a_one_sample_horizon_finishes_with_nulls(short_paper):
    out, code, _ = short_paper
    assert code == 0
    runs = json.loads((out / "runs.json").read_text())  # strict JSON: no NaN
    chatter = runs[0]["metrics"]["metrics"]["tau_chatter"]
    assert chatter == [None, None]  # RMS of sample-to-sample changes: none in one sample
    assert (out / "ablation.csv").exists()
    assert "undefined metrics (tau_chatter)" in (out / "report.md").read_text()


def test_paper_removes_the_files_of_studies_it_does_not_run(short_paper):
    out, _, stale = short_paper
    assert [name for name in stale if (out / name).exists()] == []


# -- item 18: a controller listed twice ----------------------------------------------------


def test_codegen_report_refuses_a_controller_given_twice(capsys):
    _one_line(capsys, ["codegen", "report", "--controllers", "tdc,tdc"], 2, "tdc given twice")


def test_a_closed_pipe_on_stdout_is_no_traceback(tmp_path):
    """``symtdc ... | true``: the reader is gone before the metrics are printed; like other
    Unix tools the command ends quietly (exit 1), with no traceback and no error line."""
    import subprocess
    import sys

    cmd = f"'{sys.executable}' -m symtdc.cli simulate --time 0.05 --quiet | true"
    out = subprocess.run(
        ["bash", "-c", cmd], cwd=tmp_path, capture_output=True, text=True, check=False
    )
    assert out.returncode == 0  # the pipeline's, i.e. true's
    assert out.stderr == ""


def test_a_command_parses_without_the_other_commands_modules(tmp_path):
    # symtdc.cli.main builds only the named command's parser: bad input to `tde check`
    # exits 2 before cvxpy, matplotlib, codegen or another command's module is imported
    code = (
        "import sys; from symtdc.cli.main import main; c = main(['tde', 'check', "
        "'--samples', '0']); print(c, sorted(m for m in ('cvxpy', 'matplotlib', "
        "'symtdc.codegen', 'symtdc.tuning', 'symtdc.cli.lmi', 'symtdc.cli.batch') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, check=True)  # fmt: skip
    assert out.stdout.split() == ["2", "[]"], out.stdout
    assert out.stderr.startswith("symtdc: error: --samples") and "Traceback" not in out.stderr
