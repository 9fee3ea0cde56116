"""``symtdc paper`` end to end, its regression values, and the adaptive gains' bounds."""

from __future__ import annotations

import contextlib
import csv
import logging

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.controllers import build_controller
from symtdc.experiment import Experiment
from symtdc.reproduction import reproduce
from symtdc.reproduction.paper_values import FIGURES
from symtdc.reproduction.report import CHOICES


class _Lines(logging.Handler):
    def __init__(self, lines: list[str]) -> None:
        super().__init__(logging.INFO)
        self.lines = lines

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


@contextlib.contextmanager
def _log_lines(name: str, lines: list[str]):
    """The INFO records of logger ``name`` while the block runs, as text in ``lines``."""
    handler = _Lines(lines)
    logger = logging.getLogger(name)
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_reproduction_end_to_end_on_a_short_horizon(tmp_path):
    lines: list[str] = []
    with _log_lines("symtdc.reproduction.paper", lines):
        rep = reproduce(tmp_path, time_s=0.2)
    for num in FIGURES:
        assert (tmp_path / f"fig{num:02d}.png").stat().st_size > 10_000
    rows = {r["controller"]: r for r in _rows(tmp_path / "table1.csv")}
    assert list(rows) == ["tdc", "agsm", "velocity-free"]
    # the paper's figures beside ours
    assert float(rows["tdc"]["paper_e_max1"]) == 0.3133
    # with the erratum M̄ every row of Table 1 runs
    assert [r["status"] for r in rows.values()] == ["ok", "ok", "ok"]
    md = (tmp_path / "table1.md").read_text()
    assert "Proposed control" in md and "0–0.03394" in md
    report = (tmp_path / "report.md").read_text()
    for eq, _, _ in CHOICES:
        assert eq in report
    assert "## Ablation" in report and "F = model" in report
    assert "## Erratum" in report and "**decimal slip**" in report
    erratum = _rows(tmp_path / "erratum.csv")
    assert erratum[0]["run"].startswith("diverged at t = 0.009")  # M̄ as printed
    ablation = _rows(tmp_path / "ablation.csv")
    assert ablation[0]["case"] == "baseline" and len(ablation) == len(rep.ablation)
    printed = next(o for o in rep.ablation if o.label == "agsm, M̄ as printed")
    assert printed.diverged_at == pytest.approx(0.009) and "Lemma 2 fails" in printed.case.note
    assert len(lines) == 3 + 9 + len(rep.ablation)  # one progress line per run
    assert lines[0].startswith(f"[ 1/{len(lines)}] tdc: ok")


def test_sensitivity_and_noise_studies_complete(tmp_path):
    rep = reproduce(tmp_path, time_s=0.05, sensitivity=True, noise=True)
    report = (tmp_path / "report.md").read_text()
    assert "Remark 4 claims" in report
    # gamma x 10 = 5 leaves 0 < gamma < 1 of eq. (18): reported, not run
    skipped = [o.label for o in rep.sensitivity if o.invalid is not None]
    assert skipped == ["gamma ×10"]
    assert len(rep.sensitivity) == 14
    noise = _rows(tmp_path / "noise.csv")
    assert len(noise) == 12 and all(float(r["chatter1"]) >= 0 for r in noise)
    assert (tmp_path / "noise_error.png").exists() and (tmp_path / "noise_torque.png").exists()


#: e_max of the comparison controller with the erratum M̄ = diag{0.1, 0.09}, 10 s
AGSM_E_MAX = [0.1165241669, 0.0722479199]


@pytest.mark.slow
def test_ten_second_numbers_are_pinned(tmp_path):
    """Our 10 s numbers (not the paper's), so that a change that moves them is seen.

    rtol 1e-6: the runs are deterministic; the tolerance allows for libm and compiler
    differences in the last bits, amplified over 10 000 steps.
    """
    rep = reproduce(tmp_path, time_s=10.0)
    got = {k: o.e_max() for k, o in rep.main.items()}
    assert got["tdc"] == pytest.approx([0.0736712601, 0.0908663555], rel=1e-6)
    assert got["velocity-free"] == pytest.approx([0.3152054384, 0.1816445131], rel=1e-6)
    assert got["agsm"] == pytest.approx(AGSM_E_MAX, rel=1e-6)


@pytest.mark.parametrize(
    ("controller", "adaptive", "field"),
    [
        ("velocity-free", "printed", "KGE"),
        ("velocity-free", "plestan", "KGE"),
        ("velocity-free", "s-only", "KGE"),
        ("age", "printed", "KGE"),
    ],
)
def test_adaptive_gains_stay_nonnegative_and_bounded(controller, adaptive, field):
    res = Experiment.from_fields(controller=controller, adaptive=adaptive, time=5.0).run()
    K = res[field]
    assert np.all(np.isfinite(K)) and K.min() >= 0.0
    half = K.shape[0] // 2
    if adaptive == "printed":
        # bounded (Lemma 3): the second half of the run reaches no higher than the first
        assert K[half:].max() <= 1.05 * K[:half].max()
    else:
        # plestan and s-only grow while |S| > psi, which holds almost always here: slow,
        # near-linear growth (at most |S|_max / alpha per second); bounded on this horizon
        assert K[-1].max() < 5.0


def test_agsm_switching_gain_is_nonnegative_until_it_diverges():
    from symtdc.errors import DivergenceError

    with pytest.raises(DivergenceError) as err:
        Experiment.from_fields(controller="agsm", time=1.0, sets={"Mbar": (1.0, 0.9)}).run()
    assert err.value.result["K"].min() >= 0.0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["paper", "--time", "-1"], "time"),
        (["paper", "--time", "0.0015"], "whole number of samples"),
        (["simulate", "--controller", "velocity-free", "--velocity", "measured"], "observer"),
        (["simulate", "--controller", "tdc", "--adaptive", "plestan"], "no adaptive law"),
        (["simulate", "--controller", "agsm", "--adaptive", "printed"], "plestan"),
        (["simulate", "--controller", "age", "--observer-substeps", "0"], "observer_substeps"),
        (["simulate", "--controller", "age", "--observer-f", "model"], "velocity 'observer' only"),
        (["simulate", "--controller", "velocity-free", "--set", "gamma=1.5"], "gamma"),
        (["simulate", "--controller", "velocity-free", "--set", "T=0,1"], "positive definite"),
        (["simulate", "--controller", "agsm", "--set", "beta=-1"], "beta"),
        (["simulate", "--controller", "ge", "--set", "KGE=1"], "2 values"),
        (["simulate", "--controller", "tdc", "--set", "k1=1"], "unknown name"),
    ],
)
def test_bad_input_to_new_controllers_and_options(argv, message, capsys):
    assert main([*argv, "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_paper_out_must_be_a_writable_directory(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert main(["paper", "--out", str(f), "--quiet"]) == 2
    assert "is a file; expected a folder" in capsys.readouterr().err


def test_observer_velocity_source_needs_no_velocity_sensor():
    c = build_controller("velocity-free")
    assert "dq" not in c.y_layout.names


class _Stub:
    def __init__(self, e, diverged=None):
        self._e, self.diverged_at, self.invalid = e, diverged, None

    def e_max(self):
        return self._e


@pytest.mark.parametrize(
    ("e", "diverged", "verdict"),
    [
        ([1.02, 2.05], None, "both larger"),
        ([1.005, 1.99], None, "unchanged"),
        ([0.9, 2.0], None, "smaller"),
        ([1.5, 1.0], None, "mixed"),
        ([0.1, 0.1], 3.0, "diverged"),
    ],
)
def test_remark4_classification_uses_a_one_percent_band(e, diverged, verdict):
    from symtdc.reproduction.studies import classify

    assert classify([1.0, 2.0], _Stub(e, diverged)) == verdict  # type: ignore[arg-type]
