"""The metrics, defined once: the per-sample CasADi update (folded here), that update
folded over arrays (MetricAccumulator) and the finaliser agree with the formulas of METRIC_DOCS,
and a sweep row carries the single run's metrics, also for a run that diverged."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from symtdc.errors import DivergenceError
from symtdc.experiment import Experiment
from symtdc.layout import SENSOR_SIGNALS, SENSORS, Field, Layout, read_sensors, state_layout
from symtdc.simulation.result import (
    METRIC_DOCS,
    MetricAccumulator,
    accumulate,
    finalise,
    initial,
    metric_layout,
)
from symtdc.sweep import run_batch
from symtdc.sweep.spec import Case


def _by_hand(e: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
    """METRIC_DOCS written out, over whole (N, n) arrays."""
    d = np.diff(tau, axis=0)
    return {
        "e_abs_min": np.abs(e).min(axis=0),
        "e_abs_max": np.abs(e).max(axis=0),
        "e_rms": np.sqrt((e**2).mean(axis=0)),
        "tau_abs_max": np.abs(tau).max(axis=0),
        "tau_tv": np.abs(d).sum(axis=0),
        "tau_chatter": np.sqrt((d**2).mean(axis=0)),
    }


def _fold(e: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The running state after a CasADi fold of the per-sample update."""
    n = e.shape[1]
    acc, es, ts = (ca.SX.sym(k, s) for k, s in (("acc", metric_layout(n).size), ("e", n), ("t", n)))
    step = ca.Function("update", [acc, es, ts], [accumulate(acc, es, ts)])
    return np.asarray(step.fold(e.shape[0])(initial(n), e.T, tau.T)).ravel()


@pytest.fixture
def samples():
    rng = np.random.default_rng(7)
    return rng.normal(size=(157, 3)), 5.0 * rng.normal(size=(157, 3))


def test_the_fold_equals_the_formulas(samples):
    e, tau = samples
    got = finalise(_fold(e, tau), 3)
    assert set(got) == set(METRIC_DOCS)
    # sequential sums against numpy's pairwise ones: a few ulps of 157 terms
    for k, v in _by_hand(e, tau).items():
        np.testing.assert_allclose(got[k], v, rtol=1e-13, err_msg=k)


def test_chunks_of_any_size_equal_the_fold(samples):
    e, tau = samples
    acc = MetricAccumulator(3)
    for a, b in ((0, 1), (1, 1), (1, 40), (40, 41), (41, 157)):  # one, empty, many
        acc.add(e[a:b], tau[a:b])
    assert acc.count == 157
    folded = finalise(_fold(e, tau), 3)
    for k, v in acc.metrics().items():
        np.testing.assert_allclose(v, folded[k], rtol=1e-13, err_msg=k)


def test_no_sample_gives_nan_and_one_sample_has_no_chatter(samples):
    e, tau = samples
    assert all(np.isnan(v).all() for v in finalise(initial(3), 3).values())
    one = finalise(_fold(e[:1], tau[:1]), 3)
    np.testing.assert_array_equal(one["e_abs_max"], np.abs(e[0]))
    np.testing.assert_array_equal(one["tau_tv"], np.zeros(3))
    assert np.isnan(one["tau_chatter"]).all()


def test_a_diverging_sweep_case_has_the_single_runs_partial_metrics():
    # M̄ = 3 on joint 2 breaks Lemma 2 (tests/test_sweep.py): the fold stops at the
    # first bad sample, as the single run does
    sets = {"Mbar": (0.5, 3.0)}
    with pytest.raises(DivergenceError) as err:
        Experiment.from_fields(controller="tdc", time=0.3, sets=sets).run()
    (row,) = run_batch(
        Experiment.from_fields(controller="tdc", time=0.3), [Case(0, {"Mbar_2": 3.0})]
    )
    assert row.status == "diverged"
    assert row.diverged_at == pytest.approx(err.value.time)
    for k, v in err.value.result.metrics.items():
        np.testing.assert_allclose(row.metrics[k], v, rtol=1e-12, err_msg=k)


def test_every_sensor_reads_a_field_of_the_closed_loop_state():
    fields = state_layout(2, 5).names
    assert fields == ("q", "dq", "a_prev", "z")
    assert {s.state for s in SENSORS.values()} <= set(fields)
    # what each y field must read, typed here (docs/controllers.md, the contract): q the
    # sampled position, dq the true velocity, ddq_prev the last interval's acceleration
    want = {"q": "q", "dq": "dq", "ddq_prev": "a_prev"}
    assert {k: s.state for k, s in SENSORS.items()} == want
    state = {f: np.full(2, float(i + 1)) for i, f in enumerate(fields)}
    y = Layout(tuple(Field(k, 2) for k in want))
    for got, field in zip(read_sensors(y, state), want.values(), strict=True):
        np.testing.assert_array_equal(got, state[field])
    for k, words in (("q", "position"), ("dq", "velocit"), ("ddq_prev", "acceleration")):
        assert words in SENSOR_SIGNALS[k], k


def test_the_fold_equals_a_branching_loop_bit_for_bit(samples):
    """The update starts each reduction at its identity and multiplies the first dtau by
    0 instead of branching on the first sample; it must give exactly the numbers of the
    plain definition: start at the first sample, dtau from the second, in sample order."""
    e, tau = samples
    e, tau = e[:40].copy(), tau[:40].copy()
    e[0, 0], e[3, 1], tau[5, 2], tau[6, 2] = 0.0, -0.0, -0.0, 0.0  # zeros of both signs
    n = e.shape[1]
    want: dict[str, list[float]] = {k: [] for k in ("mn", "mx", "sq", "tm", "tv", "dsq")}
    for i in range(n):
        mn = mx = abs(e[0, i])
        sq, tm, tv, dsq = e[0, i] * e[0, i], abs(tau[0, i]), 0.0, 0.0
        for k in range(1, e.shape[0]):
            mn, mx = min(mn, abs(e[k, i])), max(mx, abs(e[k, i]))
            sq += e[k, i] * e[k, i]
            tm = max(tm, abs(tau[k, i]))
            d = tau[k, i] - tau[k - 1, i]
            tv, dsq = tv + abs(d), dsq + d * d
        for key, x in zip(want, (mn, mx, sq, tm, tv, dsq), strict=True):
            want[key].append(x)
    got = metric_layout(n).unpack(_fold(e, tau))
    names = ("e_abs_min", "e_abs_max", "e_sq_sum", "tau_abs_max", "dtau_abs_sum", "dtau_sq_sum")
    for key, name in zip(want, names, strict=True):
        assert got[name].tobytes() == np.array(want[key]).tobytes(), name
    assert got["count"][0] == e.shape[0]
