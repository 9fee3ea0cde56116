"""Sweep inputs a new user gets wrong: each is one line on stderr and exit 2, before any
work, or (for a CSV row's own reference) the row a single run of that case gives."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.sweep import run_batch
from symtdc.sweep.spec import csv_cases, grid_cases, parse_grid

NAMES = ("Mbar", "KD", "KP")


def _fails_cleanly(capsys, args, match):
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert match in lines[0], lines[0]
    return lines[0]


# -- item 5: a CSV row's own reference gives the row's unset q0 entries --------------------


def test_a_csv_rows_unset_q0_comes_from_its_own_reference(tmp_path):
    f = tmp_path / "cases.csv"
    f.write_text('reference,q0_1\n"sin(2*pi*t);cos(t)",0.0\n')
    base = Experiment.from_fields(controller="tdc", time=0.3)
    (row,) = run_batch(base, csv_cases(f, NAMES, 2))
    # q_d(0) of that reference is (0, cos 0) = (0, 1): the single run starting there
    single = Experiment.from_fields(
        controller="tdc", time=0.3, reference="sin(2*pi*t);cos(t)", q0=(0, 1)
    )
    ref = single.run().metrics
    for k, v in ref.items():
        np.testing.assert_allclose(row.metrics[k], v, rtol=1e-12, err_msg=k)
    assert row.metrics["e_abs_max"][1] < 0.5  # not the 1 rad jump of starting at q2 = 0


# -- item 6: two names for one entry ------------------------------------------------------


@pytest.mark.parametrize(
    "header", ["KP,KP", "KP_1,KP", "KP,KP_1", "q0,q0_2", "m_1,m_1"], ids=lambda h: h
)
def test_csv_columns_that_set_one_entry_twice_are_refused(tmp_path, header):
    f = tmp_path / "cases.csv"
    f.write_text(f"{header}\n100,200\n")
    with pytest.raises(ParameterError, match="depend on their order"):
        csv_cases(f, NAMES, 2)


def test_grid_axes_that_set_one_entry_twice_are_refused(capsys, tmp_path):
    with pytest.raises(ParameterError, match="'KP_1' and 'KP' both set 'KP'"):
        grid_cases(parse_grid(["KP=200", "KP_1=100"]), NAMES, 2)
    out = tmp_path / "g"
    args = ["sweep", "--grid", "KP=200", "--grid", "KP_1=100", "--out", str(out), "--quiet"]
    _fails_cleanly(capsys, args, "both set 'KP'")
    assert not out.exists()


# -- item 10: Monte Carlo specs -----------------------------------------------------------

GOOD = {"dist": "uniform", "low": 0.4, "high": 0.6}


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ('{"runs": "ten", "parameters": {"m": %s}}', "runs must be an integer"),
        ('{"runs": 2, "seed": "x", "parameters": {"m": %s}}', "seed must be an integer"),
        ('{"runs": 2, "seed": -1, "parameters": {"m": %s}}', "seed must be >= 0"),
        ('{"runs": 1e12, "parameters": {"m": %s}}', "runs must be <= 1000000"),
        ('{"runs": 2.5, "parameters": {"m": %s}}', "runs must be an integer"),
        ('{"runs": true, "parameters": {"m": %s}}', "runs must be an integer"),
        ('{"runs": 2, "seed": 1.5, "parameters": {"m": %s}}', "seed must be an integer"),
        ('{"runs": 2, "sed": 1, "parameters": {"m": %s}}', "'sed' was unexpected"),
        (
            '{"runs": 2, "parameters": {"m": {"dist": "uniform", "low": 0, "high": 1, "hgh": 2}}}',
            "'hgh' was unexpected",
        ),
        (
            '{"runs": 2, "parameters": {"m": {"dist": "uniform", "scale": "uniform", '
            '"low": 0, "high": 1}}}',
            'exactly one of "dist"',
        ),
        ('{"runs": 2, "runs": 3, "parameters": {"m": %s}}', "repeats the key 'runs'"),
        ('{"runs": 2, "parameters": {"m": %s, "m": %s}}', "repeats the key 'm'"),
        ('{"runs": 2, "parameters": {"m": %s, "m_1": %s}}', "both set 'm'"),
        ('{"runs": 2, "parameters": {"m": {"dist": "normal", "std": 1e400}}}', "finite"),
        ("[]", "must hold a JSON object"),
    ],
)
def test_bad_monte_carlo_specs_exit_2_before_any_work(capsys, tmp_path, spec, match):
    f = tmp_path / "mc.json"
    f.write_text(spec.replace("%s", json.dumps(GOOD)))
    out = tmp_path / "o"
    _fails_cleanly(capsys, ["sweep", "--monte-carlo", str(f), "--out", str(out), "--quiet"], match)
    assert not out.exists()


@pytest.mark.parametrize(
    ("flags", "match"), [(["--mc-seed", "-1"], "--mc-seed"), (["--runs", "0"], "--runs")]
)
def test_bad_monte_carlo_overrides_exit_2(capsys, tmp_path, flags, match):
    f = tmp_path / "mc.json"
    f.write_text(json.dumps({"runs": 2, "parameters": {"m": GOOD}}))
    args = ["sweep", "--monte-carlo", str(f), "--out", str(tmp_path / "o"), "--quiet", *flags]
    _fails_cleanly(capsys, args, match)


# -- item 11 and item 7 (sweep): options and output folders ---------------------------------


@pytest.mark.parametrize(
    ("flags", "match"),
    [
        (["--workers", "-2"], "--workers: expected a positive integer"),
        (["--workers", "0"], "--workers: expected a positive integer"),
        (["--scheduler", "notaurl"], "not a Dask scheduler address"),
        (["--batch", "0"], "--batch"),
    ],
)
def test_bad_sweep_options_exit_2(capsys, tmp_path, flags, match):
    out = tmp_path / "o"
    args = ["sweep", "--grid", "KP_1=100", "--out", str(out), "--quiet", *flags]
    _fails_cleanly(capsys, args, match)
    assert not out.exists()


def _read_only_folder(tmp_path):
    if os.geteuid() == 0:  # root writes through permissions; procfs refuses even root
        return "/proc/self"
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return str(ro)


@pytest.mark.parametrize("where", ["file", "under-file", "read-only"])
@pytest.mark.parametrize("command", ["sweep", "bench", "cache"])
def test_unwritable_output_folders_exit_2(capsys, tmp_path, where, command):
    afile = tmp_path / "afile"
    afile.write_text("x")
    path = {
        "file": str(afile),
        "under-file": str(afile / "sub"),
        "read-only": _read_only_folder(tmp_path),
    }[where]
    if command == "sweep":
        args = ["sweep", "--grid", "KP_1=100", "--out", path, "--quiet"]
    elif command == "bench":
        args = ["bench", "--quick", "--out", path]
    else:
        args = [
            "sweep", "--grid", "KP_1=100", "--compiled", "--cache-dir", path, "--quiet",
            "--out", str(tmp_path / "o"),
        ]  # fmt: skip
    _fails_cleanly(capsys, args, "--cache-dir" if command == "cache" else "--out")
