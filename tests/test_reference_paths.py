"""Any expression of t as q_d (set points, ramps, polynomials, sums of sines, one per
joint or one for all) runs in every run path with the same metrics, and those metrics
are the ones of the numpy loop written from the definitions
(tests/test_closed_loop_independent.py), fed derivatives taken by hand.

A set point's derivatives are structural zeros in CasADi; they used to be dropped from
the reference's outputs, so a constant or a ramp gave fewer input rows than the loop
reads: NaN metrics on the interpreted path, a fake divergence on the compiled one, and a
segmentation fault for a long enough ramp (issue 21, point 1).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from test_closed_loop_independent import independent_run

from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.sweep import run_batch
from symtdc.sweep.spec import Case

#: samples of each run: long enough for the torque to react to the reference, short
#: enough for the numpy loop (RK4 x 4 in Python)
SAMPLES = 120
H = 1e-3

coef = st.floats(-1.5, 1.5, allow_nan=False).map(lambda v: round(v, 6))


@st.composite
def joint_reference(draw):
    """(text, q, dq, ddq): one joint's q_d(t) as text, and as numpy functions whose
    derivatives are written by hand (not by CasADi)."""
    kind = draw(st.sampled_from(["constant", "ramp", "polynomial", "sines"]))
    if kind == "constant":
        c = draw(coef)
        return (f"{c!r}", lambda t: c + 0 * t, lambda t: 0 * t, lambda t: 0 * t)
    if kind in ("ramp", "polynomial"):
        degree = 1 if kind == "ramp" else draw(st.integers(2, 3))
        a = [draw(coef) for _ in range(degree + 1)]
        text = " + ".join(f"({c!r})*t**{i}" for i, c in enumerate(a))
        P = np.polynomial.Polynomial(a)
        return (text, P, P.deriv(1), P.deriv(2))
    terms = [
        (draw(st.floats(0.0, 1.0)), draw(st.floats(0.5, 12.0)), draw(st.floats(-3.0, 3.0)))
        for _ in range(draw(st.integers(1, 3)))
    ]
    terms = [tuple(round(v, 6) for v in term) for term in terms]
    text = " + ".join(f"{A!r}*sin({w!r}*t + ({p!r}))" for A, w, p in terms)
    return (
        text,
        lambda t: sum(A * np.sin(w * t + p) for A, w, p in terms),
        lambda t: sum(A * w * np.cos(w * t + p) for A, w, p in terms),
        lambda t: sum(-A * w * w * np.sin(w * t + p) for A, w, p in terms),
    )


@st.composite
def references(draw):
    """(text for --reference, numpy reference t -> (q_d, q̇_d, q̈_d)) on two joints."""
    first = draw(joint_reference())
    joints = [first, first] if draw(st.booleans()) else [first, draw(joint_reference())]
    text = first[0] if joints[1] is first else "; ".join(j[0] for j in joints)

    def numeric(t):
        return tuple(np.array([float(j[i](t)) for j in joints]) for i in (1, 2, 3))

    return text, numeric


def _numpy_metrics(Q, TAU, reference):
    E = np.array([reference(k * H)[0] for k in range(len(Q))]) - Q
    dtau = np.diff(TAU, axis=0)
    return {
        "e_abs_min": np.abs(E).min(axis=0),
        "e_abs_max": np.abs(E).max(axis=0),
        "e_rms": np.sqrt((E**2).mean(axis=0)),
        "tau_abs_max": np.abs(TAU).max(axis=0),
        "tau_tv": np.abs(dtau).sum(axis=0),
        "tau_chatter": np.sqrt((dtau**2).mean(axis=0)),
    }


#: rounding of the same arithmetic in another order (see the independent loop's test):
#: e ~1e-11 rad absolute; tau-based metrics ~1e-8 relative
TOLERANCE = {
    "e_abs_min": (0, 1e-11), "e_abs_max": (0, 1e-11), "e_rms": (0, 1e-11),
    "tau_abs_max": (1e-8, 1e-8), "tau_tv": (1e-7, 1e-7), "tau_chatter": (1e-7, 1e-7),
}  # fmt: skip


@pytest.mark.toolchain
@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(ref=references())
def test_every_run_path_gives_the_metrics_of_the_numpy_loop(gcc, tmp_path, ref):
    text, numeric = ref
    cache = str(tmp_path / "cache")
    interpreted = Experiment.from_fields(time=SAMPLES * H, reference=text)
    res = interpreted.resolve()
    assert res.params == ArmParams.paper()  # the numpy loop's plant
    runs = {
        "interpreted": interpreted.run().metrics,
        "compiled": Experiment.from_fields(time=SAMPLES * H, reference=text, compiled=True)
        .run(cache=cache)
        .metrics,
    }
    for compiled in (False, True):
        base = Experiment.from_fields(time=SAMPLES * H, compiled=compiled)
        (row,) = run_batch(base, [Case(0, {"reference": text})], cache=cache)
        assert row.status == "ok", row.status
        runs[f"sweep{' compiled' if compiled else ''}"] = row.metrics
    Q, TAU = independent_run(res.gains, "ideal", 1, SAMPLES, reference=numeric)
    expected = _numpy_metrics(Q, TAU, numeric)
    for path, metrics in runs.items():
        for name, value in expected.items():
            rtol, atol = TOLERANCE[name]
            assert_allclose(metrics[name], value, rtol=rtol, atol=atol, err_msg=f"{path} {name}")


@given(ref=references(), N=st.integers(1, 50))
@settings(max_examples=40, deadline=None)
def test_a_reference_samples_three_n_rows_whatever_its_derivatives(ref, N):
    text, numeric = ref
    t = np.arange(N) * 0.01
    R = Reference.parse(text, 2).sample(t)
    assert R.shape == (6, N)
    expected = np.array([np.concatenate(numeric(tk)) for tk in t]).T
    assert_allclose(R, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("text", ["0.5", "t", "0.5; -0.25", "1 + 0*t", "t**2; 0.3"])
def test_the_issue_references_run_interpreted(text):
    r = Experiment.from_fields(time=0.2, reference=text).run()
    assert r.diverged_at is None
    assert np.isfinite(r.metrics["e_abs_max"]).all()
    assert max(r.metrics["e_abs_max"]) < 0.05  # tracked (the issue's MCU: 2e-4 rad at 0.5)


@pytest.mark.toolchain
def test_a_ramp_on_a_fresh_cache_runs_compiled_in_a_new_process(gcc, tmp_path):
    # the issue's segmentation fault: `simulate --time 2 --reference t --compiled`
    cmd = [sys.executable, "-m", "symtdc.cli", "simulate", "--time", "2", "--reference", "t",
           "--compiled", "--cache-dir", str(tmp_path / "c"), "--json", "r.json",
           "--quiet"]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "nan" not in out.stdout and "diverged" not in out.stdout + out.stderr
    got = json.loads((tmp_path / "r.json").read_text())["metrics"]
    ramp = Experiment.from_fields(time=2.0, reference="t").run()  # interpreted, in this process
    for k, v in ramp.metrics.items():
        assert_allclose(got[k], v, rtol=1e-12, atol=1e-15, err_msg=k)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sin(t);", "expression 2 of 2 in 'sin(t);' is empty"),
        (";sin(t)", "expression 1 of 2"),
        (";", "is empty"),
        ("sin(t);;", "is empty"),
        ("", "no expression given"),
        ("   ", "no expression given"),
        ("1e6+0*t", "q_d = 1e+06 rad on joint 1 at t = 0 s"),
        ("0.5; 2000", "q_d = 2000 rad on joint 2"),
        ("2000*t", "dq_d/dt = 2000 rad/s on joint 1"),
        ("t*1e4", "dq_d/dt = 10000 rad/s"),
        ("1/(t-0.1)", "dq_d/dt = -1040.58 rad/s on joint 1 at t = 0.069 s"),
        ("log(t)", "not finite at t = 0 s"),
    ],
)
def test_references_that_cannot_be_tracked_are_refused(text, message):
    with pytest.raises(ParameterError, match=_escaped(message)):
        Experiment.from_fields(time=0.2, reference=text).resolve()


def _escaped(message: str) -> str:
    import re

    return re.escape(message)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sin(t);", "is empty"),
        ("1e6+0*t", "beyond the divergence limit"),
        ("sqrt(t-1)", "not finite"),
    ],
)
def test_a_sweep_case_with_such_a_reference_is_invalid_not_diverged(text, message):
    cases = [Case(0, {"reference": "0.5"}), Case(1, {"reference": text})]
    ok, bad = run_batch(Experiment.from_fields(time=0.1), cases)
    assert ok.status == "ok" and math.isfinite(ok.metrics["e_rms"][0])
    assert bad.status.startswith("invalid: case 1: ") and message in bad.status, bad.status


@pytest.mark.toolchain
def test_a_set_point_sweep_case_runs_compiled_as_the_single_run(gcc, tmp_path):
    # the issue: a sweep case whose reference is 0.5 was recorded as diverged, exit 0
    base = Experiment.from_fields(time=0.3, compiled=True)
    (row,) = run_batch(base, [Case(0, {"reference": "0.5"})], cache=str(tmp_path))
    single = Experiment.from_fields(time=0.3, reference="0.5").run()
    assert row.status == "ok"
    for k, v in single.metrics.items():
        assert_allclose(row.metrics[k], v, rtol=1e-12, atol=1e-15, err_msg=k)


@pytest.mark.toolchain
def test_a_set_point_and_a_ramp_run_on_the_emulated_mcu(tmp_path, capsys):
    # the generated reference kernel reads the reference Function: its derivatives must
    # be there as values for a set point (joint 1) and a ramp (joint 2)
    from codegen_support import require_host_gcc, require_qemu

    from symtdc.cli.main import main

    require_qemu()
    require_host_gcc()
    js = tmp_path / "pil.json"
    rc = main(["codegen", "--controller", "tdc", "--reference", "0.5; 0.2*t", "--out",
               str(tmp_path / "c"), "--target", "cortex-m4f", "--pil", "--pil-time", "0.3",
               "--json", str(js)])  # fmt: skip
    assert rc == 0, capsys.readouterr().out
    pil = json.loads(js.read_text())["pil"]
    assert pil["passed"] and not pil["diverged"]["mcu"]
    single = Experiment.from_fields(time=0.3, reference="0.5; 0.2*t").run()
    assert_allclose(pil["e_abs_max"]["simulation"], single.metrics["e_abs_max"], rtol=1e-9)
    assert_allclose(pil["e_abs_max"]["mcu"], single.metrics["e_abs_max"], rtol=1e-6, atol=1e-9)


def test_tune_evaluates_a_set_point_reference(tmp_path, capsys):
    # tune's evaluation runs the sweep's cases of its scenario: a set point must score
    # a finite objective, not a divergence
    from symtdc.cli.main import main

    out = tmp_path / "tu"
    rc = main(["tune", "--reference", "0.5", "--time", "0.2", "--generations", "1",
               "--popsize", "2", "--out", str(out), "--workers", "1"])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0, text
    history = (out / "history.csv").read_text().splitlines()
    rows = [r.split(",") for r in history[1:]]
    head = history[0].split(",")
    feasible = [r for r in rows if r[head.index("feasible")] == "1"]
    assert feasible and all(math.isfinite(float(r[head.index("objective")])) for r in feasible)
