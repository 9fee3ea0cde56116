"""The symtdc command: outputs, exit codes, and a clear error for each bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from symtdc.cli.main import main


def test_simulate_writes_csv_json_png(tmp_path, capsys):
    rc = main(
        [
            "simulate",
            "--time",
            "0.5",
            "--quiet",
            "--csv",
            str(tmp_path / "a.csv"),
            "--json",
            str(tmp_path / "a.json"),
            "--plot",
            str(tmp_path / "a.png"),
            "--set",
            "KP=100,100",
        ]
    )
    assert rc == 0
    js = json.loads((tmp_path / "a.json").read_text())
    assert len(js["metrics"]["e_abs_max"]) == 2 and len(js["metrics"]["e_abs_min"]) == 2
    assert js["settings"]["controller"]["gains"]["KP"] == [100.0, 100.0]
    assert js["settings"]["simulation"]["samples"] == 500
    data = np.genfromtxt(tmp_path / "a.csv", delimiter=",", skip_header=1)
    assert data.shape[0] == 500
    assert np.isclose(np.abs(data[:, 9]).max(), js["metrics"]["e_abs_max"][0])  # e_1 column
    assert (tmp_path / "a.png").stat().st_size > 1000
    assert "e_abs_max" in capsys.readouterr().out


def test_divergence_exits_1_and_keeps_the_partial_csv(tmp_path, capsys):
    rc = main(
        [
            "simulate",
            "--model",
            "lagrange",
            "--quiet",
            "--csv",
            str(tmp_path / "l.csv"),
            "--json",
            str(tmp_path / "l.json"),
        ]
    )
    assert rc == 1
    err = capsys.readouterr().err
    assert "diverged at t =" in err
    js = json.loads((tmp_path / "l.json").read_text())
    assert js["diverged"] is True and js["diverged_at"] > 0
    rows = (tmp_path / "l.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == js["samples"] > 0


def test_model_check_reports_the_misprints(capsys):
    assert main(["model", "check", "--model", "printed", "--against", "lagrange", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert sorted(d["entry"] for d in report["differences"]) == ["C12", "G1", "M12", "M21"]
    assert main(["model", "check", "--model", "printed", "--against", "lagrange", "--strict"]) == 3
    assert main(["model", "check", "--model", "lagrange", "--links", "3", "--strict"]) == 0
    # property failures alone, and differences alone, each make --strict fail
    assert main(["model", "check", "--model", "printed", "--strict"]) == 3
    assert main(["model", "check", "--model", "lagrange", "--against", "lagrange", "--strict"]) == 0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "KP=1,2,3"], "--set KP: expected 2 values"),  # wrong dimensions
        (["--set", "Mbar=1,-0.1"], "positive definite"),
        (["--set", "KD=-1,5"], "KD: must be >= 0"),
        (["--step", "0"], "h (--step): must be > 0"),
        (["--step=-1e-3"], "must be > 0"),
        (["--delay-steps", "0"], "positive integer"),
        (["--set", "m=nan,0.5"], "finite"),
        (["--set", "KP"], "expected NAME=VALUES"),
        (["--set", "KP=1,abc"], "comma-separated numbers"),
        (["--set", "Kx=1,1"], "unknown name 'Kx'"),
        (["--model", "printed", "--links", "3"], "2-link"),
        (["--q0", "0,0,0"], "q0: expected 2 values"),
        (["--reference", "sin(2*pi*t); cos(t); t"], "expected 1 or 2 expressions"),
        (["--reference", "__import__('os')"], "not allowed"),
        (["--integrator", "cvodes", "--friction", "sign"], "cannot step through sign"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(argv, needle, capsys):
    rc = main(["simulate", "--quiet", *argv])
    assert rc == 2
    assert needle in capsys.readouterr().err


def test_mismatched_lengths_name_the_gain(capsys):
    assert main(["simulate", "--model", "lagrange", "--links", "3", "--set", "KP=1,2"]) == 2
    err = capsys.readouterr().err
    assert "--set KP: expected 3 values (one per joint), got 2" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["--controller", "pid"],
        ["--integrator", "euler"],
        ["--measurement", "kalman"],
        ["--time", "ten"],
    ],
)
def test_unknown_names_are_rejected_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", *argv])
    assert info.value.code == 2
    assert "invalid" in capsys.readouterr().err


def test_unknown_model_name_is_one_line(capsys):
    # --model takes urdf:PATH as well, so the name is checked after parsing (exit 2 too)
    assert main(["simulate", "--model", "urdf"]) == 2
    err = capsys.readouterr().err
    assert "model: unknown name 'urdf'" in err and "urdf:PATH" in err
    assert err.count("\n") == 1


def test_every_subcommand_has_help():
    for argv in (
        ["--help"],
        ["simulate", "--help"],
        ["model", "--help"],
        ["model", "check", "--help"],
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 0


def test_console_script_runs(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "symtdc.cli",
            "simulate",
            "--time",
            "0.2",
            "--quiet",
            "--json",
            str(tmp_path / "s.json"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "s.json").read_text())["settings"]["model"]["name"] == "printed"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--json", "/proc/symtdc/x.json"], "cannot create folder"),
        (["--csv", "/proc/x.csv"], "cannot write"),
        (["--plot", "out.txt"], "cannot write '.txt' files"),
        (["--seed=-1"], "seed: expected an integer >= 0"),
        (["--set", "m=0.5"], "--set m: expected 2 values"),
        (["--set", "g=1,2"], "--set g: expected one value"),
        (["--set", "KP=1,1", "--set", "KP=2,2"], "given twice"),
        (["--reference", "1,2"], "must be one scalar expression"),
        (["--model", "lagrange", "--set", "lc=0,0"], "M(q0) is not positive definite"),
        (["--time", "0.0015"], "whole number of samples"),
        (["--substeps", "0"], "substeps: expected a positive integer"),
        (["--encoder-counts=-5"], "encoder_counts: expected a positive integer"),
        (["--noise-std=-1"], "noise_std: must be >= 0"),
        (["--model", "lagrange", "--links", "0"], "links: expected a positive integer"),
    ],
)
def test_more_bad_input_is_caught_before_the_run(argv, needle, tmp_path, capsys):
    argv = [str(tmp_path / a) if a.startswith("out.") else a for a in argv]
    assert main(["simulate", "--quiet", *argv]) == 2
    captured = capsys.readouterr()
    assert needle in captured.err
    assert "e_abs_max" not in captured.out  # nothing ran


def test_output_directory_passed_as_file_is_rejected(tmp_path, capsys):
    assert main(["simulate", "--quiet", "--json", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main(["model", "check", "--json", "/proc/symtdc/r.json"]) == 2


def test_set_lengths_move_point_masses_with_the_links(tmp_path):
    # --set l changes the link lengths and keeps the masses at the link ends (lc = l)
    assert (
        main(
            [
                "simulate",
                "--quiet",
                "--time",
                "0.1",
                "--set",
                "l=1.2,0.9",
                "--json",
                str(tmp_path / "l.json"),
            ]
        )
        == 0
    )
    params = json.loads((tmp_path / "l.json").read_text())["settings"]["params"]
    assert params["l"] == [1.2, 0.9] and params["lc"] == [1.2, 0.9]


def test_variable_step_divergence_is_located_to_the_sample(tmp_path, capsys):
    rc = main(
        [
            "simulate",
            "--quiet",
            "--model",
            "lagrange",
            "--integrator",
            "cvodes",
            "--json",
            str(tmp_path / "c.json"),
        ]
    )
    assert rc == 1
    text = (tmp_path / "c.json").read_text()
    assert "NaN" not in text and "Infinity" not in text  # valid JSON
    js = json.loads(text)
    assert js["settings"]["simulation"]["integrator"] == "cvodes"
    assert js["settings"]["model"]["friction"] == "tanh"
    # rk finds the state beyond the limit at 6 ms; cvodes must not report t = 0
    assert js["diverged_at"] == pytest.approx(0.006) and js["samples"] == 6


def test_difference_measurement_starts_away_from_zero():
    # q_d(0) = 1: with the warm start the zeroed history is filled from q(0) on the first
    # step; with --cold-start the first difference sees a jump of 1 rad / 1 ms
    argv = [
        "simulate",
        "--quiet",
        "--time",
        "1",
        "--reference",
        "cos(2*pi*t)",
        "--measurement",
        "difference",
    ]
    assert main(argv) == 0
    assert main([*argv, "--cold-start"]) == 1


def test_model_check_takes_a_box_and_arm_parameters(capsys):
    argv = [
        "model",
        "check",
        "--model",
        "lagrange",
        "--links",
        "3",
        "--set",
        "I=0.1,0.1,0.1",
        "--q-max",
        "1",
        "--samples",
        "16",
        "--json",
    ]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["params"]["I"] == [0.1, 0.1, 0.1] and report["box"]["q_max"] == 1.0
    assert all(c["passed"] for c in report["checks"]["lagrange"])


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "KP=1,1"], "unknown name 'KP'"),
        (["--dq-max=-1"], "--dq-max: must be > 0"),
        (["--samples", "0"], "--samples: expected a positive integer"),
        (["--model", "printed", "--links", "3"], "2-link"),
        (["--set", "m=1,1,1"], "expected 2 values"),
    ],
)
def test_model_check_bad_input(argv, needle, capsys):
    assert main(["model", "check", *argv]) == 2
    assert needle in capsys.readouterr().err


def test_simulate_imports_nothing_it_does_not_use(tmp_path):
    # start-up time of 'symtdc simulate': matplotlib only with --plot, and neither the
    # LMI tools (cvxpy) nor the C generator for a simulation; checked in a fresh process
    code = (
        "import sys\n"
        "from symtdc.cli.main import main\n"
        "rc = main(['simulate', '--time', '0.05', '--quiet', '--json', sys.argv[1]])\n"
        "heavy = ('matplotlib', 'cvxpy', 'symtdc.lmi', 'symtdc.codegen', 'scipy', 'mujoco')\n"
        "print(rc, sorted(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "s.json")],
        capture_output=True, text=True, check=True, cwd=tmp_path,
    )  # fmt: skip
    assert out.stdout.split("\n")[-2] == "0 []", out.stdout


def test_the_command_line_runs_blas_on_one_thread_unless_told_otherwise(tmp_path):
    # docs/simulation.md, "Chunks, compiled code and long runs" (BLAS threads): set by the
    # command line before numpy loads, a user's own value kept, nothing set by the library
    code = "import os, sys\nimport {mod}\nprint(os.environ.get('OPENBLAS_NUM_THREADS'))\n"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}

    def value(mod, extra=None):
        out = subprocess.run(
            [sys.executable, "-c", code.format(mod=mod)], capture_output=True, text=True,
            check=True, cwd=tmp_path, env={**env, **(extra or {})},
        )  # fmt: skip
        return out.stdout.strip()

    assert value("symtdc.cli.main") == "1"
    assert value("symtdc.cli.main", {"OPENBLAS_NUM_THREADS": "4"}) == "4"
    assert value("symtdc") == "None"
