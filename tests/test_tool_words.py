"""The user sees the tool's words, not a library's (issue 21, point 8): numpy's
RuntimeWarnings, cvxpy's "Solution may be inaccurate", matplotlib's empty-legend warning
and SCS's own C-level messages never reach the terminal with a source path; what they
meant is in the result (an inf metric, an inaccurate status) or in one line of ours."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

#: what a library's warning looks like on stderr: "RuntimeWarning: ...", "UserWarning:",
#: a source path with its line ("/x/y.py:12:"), or SCS's own C output
LIBRARY = re.compile(r"Warning:|\.py:\d+|SCS could not|ERROR: SCS")

DATA = Path(__file__).parent / "data"


def _symtdc(*argv: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "symtdc.cli", *argv], capture_output=True, text=True, cwd=cwd,
        timeout=timeout,
    )  # fmt: skip


def _clean(proc: subprocess.CompletedProcess[str]) -> None:
    for name, text in (("stderr", proc.stderr), ("stdout", proc.stdout)):
        bad = [line for line in text.splitlines() if LIBRARY.search(line)]
        assert not bad, f"{name} has a library's words: {bad}"


@pytest.mark.parametrize("compiled", [False, True], ids=["interpreted", "compiled"])
def test_huge_gains_diverge_in_our_words(tmp_path, compiled):
    # the issue: numpy's "overflow encountered in square" with its source path
    extra = ["--compiled", "--cache-dir", str(tmp_path / "c")] if compiled else []
    proc = _symtdc("simulate", "--time", "0.2", "--set", "KP=1e300,1e300", "--json", "r.json",
                   "--quiet", *extra, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 1  # diverged: a run that failed, partial outputs written
    _clean(proc)
    assert "diverged at t = 0.002 s" in proc.stderr
    metrics = json.loads((tmp_path / "r.json").read_text())["metrics"]
    assert metrics["tau_abs_max"][0] > 1e290  # the overflow is in the numbers, not a warning


def test_model_check_on_a_massless_urdf_says_m_is_not_positive_definite(tmp_path):
    text = (DATA / "paper_2link.urdf").read_text()
    zero = re.sub(r'<mass value="[^"]*"', '<mass value="0"', text)
    assert zero != text
    (tmp_path / "zero.urdf").write_text(zero)
    proc = _symtdc("model", "check", "--model", "urdf:zero.urdf", cwd=tmp_path)
    _clean(proc)
    if proc.returncode == 2:  # refused as a URDF without mass: one line of ours
        assert proc.stderr.startswith("symtdc: error: ") and proc.stderr.count("\n") == 1
    else:
        assert "FAIL M positive definite" in proc.stdout


@pytest.mark.parametrize(
    ("sets", "code"),
    [
        (["L1=1e300,1e300"], 2),  # A overflows: refused, one line
        (["L2=1e300,1e300"], 2),
        (["T=1e300,1e300", "L1=1e301,1e301"], 2),
        (["chi=1e300,1e300"], 2),
        (["k1=1e300"], 2),
        (["L2=1e150,1e150"], 3),  # checked; SCS runs as the second solver, silently
    ],
)
def test_lmi_check_on_extreme_gains_prints_only_our_words(capfd, sets, code):
    # in this process, with every warning an error; capfd sees the file descriptors, so
    # what SCS's C code would print is seen too
    from symtdc.cli.main import main

    argv = ["lmi", "check"]
    for s in sets:
        argv += ["--set", s]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(argv) == code
    out, err = capfd.readouterr()
    _clean(subprocess.CompletedProcess([], code, out, err))
    if code == 2:
        assert err.startswith("symtdc: error: ") and err.count("\n") == 1


#: min R on gains whose A overflows (past the check that refuses them): SCS's linear
#: solver fails and its C code prints "ERROR: SCS could not solve the linear system ..."
SCS_PROBE = """
import sys
import numpy as np
from symtdc.lmi import solvers
from symtdc.lmi.errors import SolverError
from symtdc.lmi.programs import LemmaProgram, MinR
if sys.argv[1] == "unguarded":
    solvers._NATIVE_OUTPUT = frozenset()
prog = LemmaProgram(np.array([0.01, 0.1]), 0.0, l1=np.array([1e300, 1e300]),
                    l2=np.array([1e-3, 1e-3]))
try:
    MinR(prog, np.array([1e-4, 1e-4])).solve(0.03, "SCS")
    print("solved")
except SolverError as exc:
    print("failed:", exc.solver)
"""


def test_scs_c_output_is_kept_out_of_the_terminal(tmp_path):
    # in a fresh process, so that its file descriptors are the real ones
    runs = {}
    for mode in ("guarded", "unguarded"):
        cmd = [sys.executable, "-c", SCS_PROBE, mode]
        runs[mode] = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert "SCS could not" in runs["unguarded"].stdout  # the probe does make SCS print
    guarded = runs["guarded"]
    assert guarded.returncode == 0, guarded.stderr
    assert guarded.stdout == "failed: SCS\n"
    _clean(guarded)


def test_an_empty_convergence_plot_has_no_legend_warning(tmp_path):
    from symtdc.tuning.output import write_convergence

    history = tmp_path / "history.csv"
    with open(history, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["generation", "feasible", "objective"])
        w.writerows([[0, 0, "inf"], [1, 0, "inf"]])  # nothing feasible: nothing to label
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib's "No artists with labels" would raise
        path = write_convergence(tmp_path / "c.png", history, "all infeasible")
    assert path.stat().st_size > 0


def test_a_warning_left_is_one_line_of_ours_without_a_path(capsys):
    from symtdc.cli.main import as_tool_notes

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        as_tool_notes()
        warnings.warn("overflow encountered in square", RuntimeWarning, stacklevel=1)
        warnings.warn("overflow encountered in square", RuntimeWarning, stacklevel=1)
        warnings.warn("Solution may be inaccurate.\nTry another solver", UserWarning,
                      stacklevel=1)  # fmt: skip
    err = capsys.readouterr().err
    assert err == (
        "symtdc: note: overflow encountered in square\nsymtdc: note: Solution may be inaccurate.\n"
    )


@pytest.mark.slow
def test_tde_check_on_ur5_reports_the_optimum_without_cvxpy_warnings(tmp_path):
    # the issue: "Solution may be inaccurate" on every `tde check --robot ur5`
    proc = _symtdc("tde", "check", "--robot", "ur5", "--json", "t.json", cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    _clean(proc)
    d = json.loads((tmp_path / "t.json").read_text())
    assert d["optimal_status"] in ("optimal", "optimal_inaccurate")
    if d["optimal_status"] != "optimal":  # reported as such in the result, not warned
        assert "may be short of the optimum" in proc.stdout
    assert d["optimal_norm"] < 1 and d["holds"]


def test_an_inaccurate_optimum_is_reported_in_the_tde_report(monkeypatch, tmp_path, capsys):
    from symtdc import lemma2
    from symtdc.cli.main import main

    real = lemma2.best_diagonal_solve

    def inaccurate(*a, **k):
        return real(*a, **k)[0], "optimal_inaccurate"

    monkeypatch.setattr(lemma2, "best_diagonal_solve", inaccurate)
    out_json = tmp_path / "t.json"
    assert main(["tde", "check", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert "(solver status optimal_inaccurate: this Mbar may be short of the optimum" in out
    assert json.loads(out_json.read_text())["optimal_status"] == "optimal_inaccurate"
    monkeypatch.setattr(lemma2, "best_diagonal_solve", real)
    assert main(["tde", "check"]) == 0
    assert "may be short" not in capsys.readouterr().out  # an accurate optimum: no remark
