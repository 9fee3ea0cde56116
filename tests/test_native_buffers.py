"""The native driver touches only what it was given: every array's size, type and
layout is checked against what the C loop reads or writes, in Python before the call,
and the C loop itself refuses arguments that would make it write outside its trace
buffer. Fuzzed over shapes and lengths (issue 21, point 1: a ramp reference gave the C
loop fewer input rows than it reads, and it crashed)."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from symtdc.experiment import Experiment
from symtdc.simulation.compiled import load_native_loop
from symtdc.simulation.loop import build_closed_loop
from symtdc.simulation.result import initial
from symtdc.simulation.run import CompiledLoop

pytestmark = pytest.mark.toolchain

FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("toolchain test: gcc not found on PATH")
    cache = str(tmp_path_factory.mktemp("cache"))
    ctrl, model, res = Experiment.from_fields(time=0.05, compiled=True).build()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    run = CompiledLoop.build(loop, res.params, cache)
    native, entry = run.driver, run.entry
    U = np.asfortranarray(loop.inputs())
    good = {
        "s": loop.initial_state(res.params),
        "U": U,
        "p": np.ascontiguousarray(ctrl.p, dtype=float),
        "theta": np.ascontiguousarray(res.params.pack(), dtype=float),
        "limit": np.array([res.settings.divergence_limit]),
        "acc": initial(ctrl.n),
    }
    return loop, native, entry, good, cache


def _args(good):
    return {k: (v.copy(order="K") if isinstance(v, np.ndarray) else v) for k, v in good.items()}


def _spoiled(a: np.ndarray, how: str, draw) -> np.ndarray:
    """``a`` made unusable for the C loop in one way."""
    if how == "shorter":
        return a.ravel()[: max(0, a.size - draw(st.integers(1, a.size)))].copy()
    if how == "longer":
        return np.concatenate([a.ravel(), np.zeros(draw(st.integers(1, 40)))])
    if how == "float32":
        return a.astype(np.float32)
    if how == "int":
        return np.nan_to_num(a, posinf=0.0, neginf=0.0).astype(np.int64)
    if how == "strided":
        return np.repeat(a.ravel(), 2)[::2]
    if how == "list":
        return a.tolist()
    if how == "readonly":
        b = a.copy()
        b.flags.writeable = False
        return b
    raise AssertionError(how)


@FUZZ
@given(data=st.data())
def test_a_spoiled_vector_is_refused_before_the_call(setup, data):
    _, native, _, good, _ = setup
    name = data.draw(st.sampled_from(["s", "p", "theta", "limit", "acc"]))
    hows = ["shorter", "longer", "float32", "int", "strided", "list"]
    if name in ("s", "acc"):
        hows.append("readonly")  # written in place
    if good[name].size == 1:
        hows.remove("strided")  # one value is contiguous whatever its stride
    how = data.draw(st.sampled_from(hows))
    args = _args(good)
    args[name] = _spoiled(args[name], how, data.draw)
    with pytest.raises(ValueError, match=f"native loop: {name}"):
        native.run(**args)


@FUZZ
@given(
    rows=st.integers(0, 40),
    m=st.integers(0, 60),
    order=st.sampled_from(["F", "C"]),
    dtype=st.sampled_from([np.float64, np.float32]),
)
def test_inputs_of_another_shape_order_or_type_are_refused(setup, rows, m, order, dtype):
    _, native, _, good, _ = setup
    U = np.zeros((rows, m), dtype=dtype, order=order)
    fits = rows == native.nu and dtype == np.float64 and U.flags.f_contiguous
    args = {**_args(good), "U": U}
    if fits:
        # zero inputs (t = 0, q_d = 0) from the good state: a valid run of m samples
        assert 0 <= native.run(**args) <= m
    else:
        with pytest.raises(ValueError, match="native loop: U"):
            native.run(**args)


@FUZZ
@given(
    m=st.integers(0, 50),
    first=st.integers(-3, 60),
    every=st.integers(-2, 9),
    extra=st.integers(-5, 5),
    rows=st.sampled_from([0, -1, 1]),
)
def test_the_trace_buffer_must_hold_every_column_the_run_keeps(setup, m, first, every, extra, rows):
    _, native, _, good, _ = setup
    args = _args(good)
    args["U"] = np.asfortranarray(good["U"][:, :m])
    need = len(range(max(first, 0), m, max(every, 1)))
    cols = max(0, need + extra)
    # a column range of a larger C-ordered array, as simulate passes it
    big = np.full((native.ny + rows, cols + 7), -7.0)
    Y = big[:, 7:]
    valid = first >= 0 and every >= 1 and rows == 0 and cols >= need
    if not valid:
        with pytest.raises(ValueError, match="native loop"):
            native.run(**args, Y=Y, first=first, every=every)
        assert (big == -7.0).all()  # nothing written
        return
    done = native.run(**args, Y=Y, first=first, every=every)
    assert done == m  # the paper's arm over 50 ms does not diverge
    kept = len(range(first, done, every))
    assert np.isfinite(Y[:, :kept]).all()
    assert (Y[:, kept:] == -7.0).all() and (big[:, :7] == -7.0).all()  # nothing beyond


def test_the_c_loop_refuses_what_would_write_outside_its_buffer(setup):
    # called directly, past the Python checks: the C guard itself
    _, native, _, good, _ = setup
    fn = native.library.symtdc_run
    m = 20
    U = np.asfortranarray(good["U"][:, :m])
    ny = native.ny

    def call(Y, ldy, ycols, first=0, every=1, N=m):
        a = _args(good)
        return fn(
            a["s"].ctypes.data, U.ctypes.data, a["p"].ctypes.data, a["theta"].ctypes.data,
            a["limit"].ctypes.data, a["acc"].ctypes.data, Y.ctypes.data, ldy, ycols, N,
            first, every,
        )  # fmt: skip

    big = np.full((ny, m + 5), -7.0)
    assert call(big, m + 5, 5) == -3  # 20 kept columns, room for 5: stops, returns -3
    assert (big[:, 5:] == -7.0).all()
    for kw in ({"every": 0}, {"every": -1}, {"first": -1}, {"N": -1}):
        Y = np.full((ny, m), -7.0)
        assert call(Y, m, m, **kw) == -2, kw
        assert (Y == -7.0).all()
    Y = np.full((ny, m), -7.0)
    assert call(Y, m - 1, m) == -2  # rows closer than the columns: they would overlap
    assert call(Y, m, m) == m


@pytest.mark.parametrize("wrong", range(6))
def test_a_library_of_other_sizes_is_refused_when_loaded(setup, wrong):
    _, native, entry, _, _ = setup
    import json

    lib = entry / json.loads((entry / "manifest.json").read_text())["library"]
    sizes = [native.ns, native.nu, native.ny, native.nacc, native.np_, native.nth]
    assert load_native_loop(lib, *sizes).nu == native.nu
    sizes[wrong] += 1
    with pytest.raises(ValueError, match="built for sizes"):
        load_native_loop(lib, *sizes)


def test_ctypes_pointer_sizes_are_what_the_driver_declares(setup):
    _, native, _, _, _ = setup
    assert native.library.symtdc_run.argtypes[-1] is ctypes.c_longlong
    out = (ctypes.c_longlong * 6)()
    native.library.symtdc_run_sizes(out)
    assert list(out) == [native.ns, native.nu, native.ny, native.nacc, native.np_, native.nth]
