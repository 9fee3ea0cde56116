"""Every command estimates its cost and refuses too much before any work (issue 21,
point 5), and ``tune`` refuses what it could not report truthfully (point 9, point 4's
``--settle``): one line on stderr, exit 2, no traceback, in well under a second of work."""

from __future__ import annotations

import time

import pytest

from symtdc import _validate as limits
from symtdc.cli.main import main
from symtdc.cli.tune import compare_to_start
from symtdc.errors import ParameterError
from symtdc.tuning.tuner import generation_label


def _refused(capsys, args, needle):
    t0 = time.perf_counter()
    assert main(args) == 2
    took = time.perf_counter() - t0
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("symtdc: error: ") and needle in lines[0], lines[0]
    assert took < 20, f"refused only after {took:.1f} s"  # before the work, not after
    return lines[0]


CASES = [
    ("simulate-substeps-1e8", ["simulate", "--substeps", "100000000"],
     "RK4 steps per sample would take about 10 h to build"),
    ("simulate-substeps-30000", ["simulate", "--substeps", "30000"],
     "would run about 13 min"),
    ("simulate-long-and-fine", ["simulate", "--time", "1000", "--substeps", "256",
                                "--log-every", "100"], "SYMTDC_MAX_RUN_S"),
    ("simulate-12-links", ["simulate", "--model", "lagrange", "--links", "12", "--time", "1000",
                           "--substeps", "32", "--log-every", "100"], "on 12 joints"),
    ("sweep-substeps", ["sweep", "--substeps", "100000000", "--grid", "KP_1=100",
                        "--out", "{tmp}/s", "--quiet"], "RK4 steps per sample"),
    ("tde-40-links", ["tde", "check", "--model", "lagrange", "--links", "40"],
     "12002 configurations of 40 joints would take about 7 min"),
    ("tde-fine-step", ["tde", "check", "--step", "1e-6"], "SYMTDC_MAX_CHECK_S"),
    ("tde-many-samples", ["tde", "check", "--samples", "100000000"], "--samples"),
    ("tde-24-links", ["tde", "check", "--model", "lagrange", "--links", "24"],
     "of 24 joints"),
    ("tune-popsize", ["tune", "--popsize", "100000", "--out", "{tmp}/t"],
     "6300000 runs"),
    ("tune-generations", ["tune", "--generations", "1000000", "--out", "{tmp}/t"],
     "SYMTDC_MAX_TUNE_S"),
    ("tune-settle-past-horizon", ["tune", "--settle", "5", "--time", "0.2", "--out", "{tmp}/t"],
     "--settle: e_max counts after 5 s, at or past the horizon --time 0.2 s"),
    ("tune-settle-at-horizon", ["tune", "--settle", "0.3", "--time", "0.3", "--out", "{tmp}/t"],
     "at or past the horizon"),
    ("tune-default-settle-e-max", ["tune", "--objective", "e_max=1", "--time", "0.5",
                                   "--out", "{tmp}/t"], "after 1 s (default)"),
    ("tune-out-under-a-file", ["tune", "--out", "{tmp}/file/x"], "(Not a directory)"),
    ("tune-out-is-a-file", ["tune", "--out", "{tmp}/file"], "is a file; expected a folder"),
    ("tune-free-hint-tdc", ["tune", "--free", "x", "--out", "{tmp}/t"], "such as KD=1:100"),
    ("tune-free-hint-pd", ["tune", "--controller", "pd-gravity", "--out", "{tmp}/t"],
     "e.g. --free KP=1:100; the controller's gains are ['KP', 'KD']"),
    ("tune-free-hint-agsm", ["tune", "--controller", "agsm", "--free", "beta", "--out",
                             "{tmp}/t"], "such as beta=1:100"),
    ("tune-free-unknown", ["tune", "--free", "beta=1:10", "--out", "{tmp}/t"],
     "--free beta: not a gain of this controller; its gains are ['Mbar', 'KD', 'KP']"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_costly_or_meaningless_input_is_refused_first(tmp_path, capsys, args, needle):
    (tmp_path / "file").write_text("")
    _refused(capsys, [a.replace("{tmp}", str(tmp_path)) for a in args], needle)
    assert not (tmp_path / "t").exists()  # no search ran, no folder was left behind


def test_the_free_hint_never_names_a_gain_the_controller_lacks(capsys):
    from symtdc.controllers import CONTROLLER_NAMES, gains_class

    for name in CONTROLLER_NAMES:
        assert main(["tune", "--controller", name, "--free", "x"]) == 2
        line = capsys.readouterr().err.strip()
        example = line.split("such as ")[1].split("=")[0]
        velocity = "observer" if name == "velocity-free" else "measured"
        assert example in gains_class(name, velocity).default(2).layout().names, line


def test_a_limit_is_raised_by_its_variable(monkeypatch):
    with pytest.raises(ParameterError, match="SYMTDC_MAX_RUN_S"):
        limits.check_run(10_000, 30_000, 2)
    monkeypatch.setenv("SYMTDC_MAX_RUN_S", "2000")
    limits.check_run(10_000, 30_000, 2)  # 13 min is under 2000 s
    monkeypatch.setenv("SYMTDC_MAX_RUN_S", "1")
    with pytest.raises(ParameterError, match="limit of 1 s"):
        limits.check_run(1_000_000, 4, 2)  # the default 1000 s run: 20 s estimated


def test_estimates_follow_their_formulas():
    # 10 000 samples of 4 substeps on 2 joints: 10 000 x 8 x 2.5 us = 0.2 s (0.18 s measured
    # per run in a tune); compiled a fifth of it; 12 joints (12/2)^1.6 = 17.6 times more
    assert limits.run_seconds(10_000, 4, 2) == pytest.approx(0.2)
    assert limits.run_seconds(10_000, 4, 2, compiled=True) == pytest.approx(0.04)
    assert limits.run_seconds(10_000, 4, 12) / limits.run_seconds(10_000, 4, 2) == pytest.approx(
        6**1.6
    )
    assert limits.tde_check_seconds(12_002, 40) == pytest.approx(70 * 12_002 * 535e-6)


@pytest.mark.parametrize(
    ("improvement", "words"),
    [(2.5, "2.5x better"), (1 / 0.96, "1.04x better"), (0.96, "1.04x worse"), (1.0, "as good")],
)
def test_a_worse_result_is_not_called_better(improvement, words):
    assert compare_to_start(improvement).startswith(words)


def test_progress_never_counts_past_the_budget():
    assert generation_label(0, 2).startswith("initial population")
    assert [generation_label(g, 2) for g in (1, 2)] == ["generation 1/2", "generation 2/2"]
