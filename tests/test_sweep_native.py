"""Compiled sweeps on the native driver: each case runs in the C loop of single runs, on
a thread pool; rows equal the interpreted single runs of their cases."""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.errors import DivergenceError
from symtdc.experiment import Experiment
from symtdc.sweep import run_batch
from symtdc.sweep.spec import Case

CASES = [
    Case(0, {"m": 0.6, "KP": (150.0, 120.0)}),
    Case(1, {"payload": 0.1, "q0_2": 0.2, "seed": 3, "noise_std": 1e-4}),
    Case(2, {"reference": "0.5*sin(2*pi*t); 0.2*cos(t)", "dq0": 0.5}),
    Case(3, {"encoder_counts": 4096, "Fc_1": 0.1}),
    Case(4, {"Mbar_2": 3.0}),  # breaks Lemma 2: diverges
    Case(5, {"m": -1.0}),  # invalid
]
SINGLES = [
    {"sets": {"m": (0.6, 0.6), "KP": (150.0, 120.0)}},
    {"sets": {"m": (0.5, 0.6)}, "q0": (0.0, 0.2), "seed": 3, "noise_std": 1e-4},
    {"reference": "0.5*sin(2*pi*t); 0.2*cos(t)", "dq0": (0.5, 0.5)},
    {"encoder_counts": 4096, "sets": {"Fc": (0.1, 0.02)}},
    {"sets": {"Mbar": (0.5, 3.0)}},
]


@pytest.mark.toolchain
@pytest.mark.parametrize("threads", [1, 2])
def test_native_rows_equal_the_single_runs(gcc, tmp_path, threads):
    base = Experiment.from_fields(controller="tdc", time=0.3, compiled=True)
    rows = run_batch(base, CASES, cache=str(tmp_path), threads=threads)
    assert [r.case for r in rows] == [c.id for c in CASES]
    assert rows[-1].status.startswith("invalid: case 5: m")
    for row, kw in zip(rows, SINGLES, strict=False):
        try:
            ref, t_bad = Experiment.from_fields(controller="tdc", time=0.3, **kw).run(), None
        except DivergenceError as exc:
            ref, t_bad = exc.result, exc.time
        assert row.status == ("ok" if t_bad is None else "diverged")
        assert row.diverged_at == pytest.approx(t_bad) if t_bad else row.diverged_at is None
        for k, v in ref.metrics.items():
            np.testing.assert_allclose(row.metrics[k], v, rtol=1e-12, err_msg=k)
    assert rows[4].status == "diverged"


TRACED = [
    Case(0, {"m": 0.6, "KP": (150.0, 120.0)}),
    Case(1, {"payload": 0.1, "q0_2": 0.2, "seed": 3, "noise_std": 1e-4}),
    Case(2, {"reference": "0.5*sin(2*pi*t); 0.2*cos(t)", "dq0": 0.5}),
    Case(3, {"Mbar_2": 3.0}),  # breaks Lemma 2: diverges
]


@pytest.mark.parametrize(
    "how",
    [
        pytest.param({"compiled": True}, marks=pytest.mark.toolchain, id="compiled"),
        pytest.param({}, id="interpreted"),
        pytest.param({"jit": True}, marks=pytest.mark.toolchain, id="jit"),
        pytest.param({"integrator": "cvodes", "time": 0.05}, id="variable-step"),
    ],
)
@pytest.mark.parametrize("failing", [False, True], ids=["", "a-failing-case"])
def test_kept_traces_and_metrics_equal_the_single_runs(request, tmp_path, how, failing):
    """The one batch runner, in each loop of single runs (the C loop; CasADi's, fixed or
    variable step, interpreted or JIT), keeps each case's trajectory up to its first bad
    sample, and its metrics and divergence times are those of the single run of the
    case: its samples bit for bit (the same step), its metrics to 1e-13. A case that
    diverges (and makes the variable-step solver fail over a sample, where its row
    ends) changes no other case's row."""
    if how.get("compiled") or how.get("jit"):
        request.getfixturevalue("gcc")
    how = {"controller": "tdc", "time": 0.3, **how}
    cache = str(tmp_path)
    cases = TRACED if failing else TRACED[:3]
    rows = run_batch(Experiment.from_fields(**how), cases, cache=cache, threads=2, traces=True)
    for row, kw in zip(rows, SINGLES[:3] + SINGLES[4:], strict=False):
        try:
            ref, t_bad = Experiment.from_fields(**{**how, **kw}).run(cache=cache), None
        except DivergenceError as exc:
            ref, t_bad = exc.result, exc.time
        assert row.status == ("ok" if t_bad is None else "diverged")
        assert row.diverged_at == t_bad
        assert row.trace is not None
        np.testing.assert_array_equal(row.trace["t"], ref.t)
        for k in ("q", "dq", "tau", "qd", "e"):
            np.testing.assert_array_equal(row.trace[k], ref[k], err_msg=k)
        for k, v in ref.metrics.items():
            np.testing.assert_allclose(row.metrics[k], v, rtol=1e-13, err_msg=k)
    assert [r.status for r in rows] == ["ok"] * 3 + ["diverged"] * failing


def test_the_loop_key_follows_the_contents_of_a_named_file(tmp_path):
    """A gains file edited in place between two sweeps of one long-lived worker gives
    another key of the built-loop memo (and the same contents the same key)."""
    from symtdc.sweep.runner import experiment_key

    path = tmp_path / "g.json"
    path.write_text('{"a": 1}')
    exp = Experiment(controller="tdc", gains=str(path))
    first = experiment_key(exp)
    assert experiment_key(Experiment(controller="tdc", gains=str(path))) == first
    path.write_text('{"a": 2}')
    assert experiment_key(exp) != first


@pytest.mark.parametrize("chunk", [1000, 40], ids=["one-call", "full-calls"])
def test_rows_without_traces_equal_the_rows_with_them(tmp_path, chunk):
    """Without traces, CasADi's loop takes only the last state and metrics of a full
    call (``CasadiLoop.lean``) and makes a call again in full when one of its samples is
    bad: with calls of 40 samples the diverging case goes bad inside a full call, and its
    divergence time and metrics, like the other cases', are those of the traced rows."""
    how = Experiment.from_fields(controller="tdc", time=0.3, chunk=chunk)
    lean = run_batch(how, TRACED, cache=str(tmp_path), threads=1, traces=False)
    full = run_batch(how, TRACED, cache=str(tmp_path), threads=1, traces=True)
    assert [r.status for r in lean] == ["ok"] * 3 + ["diverged"]
    for a, b in zip(lean, full, strict=True):
        assert (a.status, a.diverged_at) == (b.status, b.diverged_at)
        for k, v in b.metrics.items():
            np.testing.assert_allclose(a.metrics[k], v, rtol=1e-13, err_msg=k)
