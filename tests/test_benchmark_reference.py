"""The yardsticks of ``symtdc bench`` against the simulator: the hand-written C loop
(symtdc/benchmark/reference_loop.c) and the plain-Python ``math`` loop compute the same
closed loop as :func:`symtdc.simulation.simulate`, with no CasADi in them.

Tolerance: the same arithmetic in another order (the LDL^T solve, RK4 stages and metric
sums written by hand), so the runs differ by rounding, ~1e-16 per operation, which the
stable closed loop does not amplify over 10 000 samples (measured: below 1e-14); 1e-9 on
e_abs_max leaves room and still fails on any change of model, gain, integrator or start
(the acceleration reading a_prev(0) = fd(x(0), 0) changes e_abs_max by ~1e-3 relative).
"""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from symtdc.benchmark.reference import (
    CONTROLLERS,
    build_reference,
    plain_python_run,
    run_reference,
)
from symtdc.experiment import Experiment


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    return build_reference(tmp_path_factory.mktemp("ref"))


@pytest.fixture(scope="module")
def simulated():
    return {c: Experiment(controller=c).run() for c in CONTROLLERS}


@pytest.mark.toolchain
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_hand_written_c_matches_simulate(gcc, exe, simulated, controller):
    c = run_reference(exe, controller, runs=2)
    r = simulated[controller]
    assert not c["diverged"] and c["count"] == 10000
    assert_allclose(c["e_abs_max"], r.metrics["e_abs_max"], rtol=1e-9, atol=0)
    for key in ("e_rms", "tau_abs_max", "tau_tv", "tau_chatter"):
        assert_allclose(c[key], r.metrics[key], rtol=1e-9, atol=0, err_msg=key)


@pytest.mark.toolchain
def test_hand_written_c_rejects_an_unknown_controller(gcc, exe):
    import subprocess

    out = subprocess.run([str(exe), "agsm"], capture_output=True, text=True, check=False)
    assert out.returncode == 2 and "tdc or velocity-free" in out.stderr


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_plain_python_loop_matches_simulate(simulated, controller):
    p = plain_python_run(controller)
    r = simulated[controller]
    assert not p["diverged"]
    assert_allclose(p["e_abs_max"], r.metrics["e_abs_max"], rtol=1e-9, atol=0)
    assert_allclose(p["e_rms"], r.metrics["e_rms"], rtol=1e-9, atol=0)


@pytest.mark.toolchain
def test_parallel_c_processes_report_their_cpu_per_run(gcc, exe):
    from symtdc.benchmark.reference import parallel_reference_runs

    one = run_reference(exe, "tdc", runs=3, seconds=0.2)
    two = parallel_reference_runs(exe, "tdc", 2, 3, seconds=0.2)
    assert two["wall_s"] > 0 and two["cpu_per_run_s"] > 0
    # each run of 200 samples costs the same work in one process or two: within the
    # load's spread, not off by the factor 2 or 3 of a wrong divisor
    assert 0.25 < two["cpu_per_run_s"] / (one["total_cpu_s"] / 3) < 4


def test_the_sweep_cpu_target_is_judged_against_the_c_on_as_many_cores():
    from symtdc.benchmark.targets import targets

    b = {
        "runs": 1000, "workers": 2, "thread_wall_s": 3.0, "thread_cpu_per_run_s": 6e-3,
        "c_cpu_per_run_s": 4e-3, "c_two_processes_wall_s": 3.0,
    }  # fmt: skip
    (alone, _) = targets({"batch": b})  # a run saved before the two-process CPU time
    assert alone.ratio == pytest.approx(1.5) and not alone.met
    (busy, _) = targets({"batch": {**b, "c_two_processes_cpu_per_run_s": 5e-3}})
    assert busy.ratio == pytest.approx(1.2) and busy.met
    assert "1.50x" in busy.measured  # the one-process ratio stays in view
    rounds = {"rounds": 3, "thread_cpu_to_c_busy_paired": 1.1, "thread_cpu_to_c_alone_paired": 1.4}
    (paired, _) = targets({"batch": {**b, "c_two_processes_cpu_per_run_s": 5e-3, **rounds}})
    assert paired.ratio == pytest.approx(1.1) and "1.40x" in paired.measured
    assert "median of 3 paired ratios" in paired.judged_on
