"""The host proof of the generated C, for every registered controller: built with the
strict flags, called through ctypes, compared with the CasADi Function it came from."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from codegen_support import require_host_gcc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from symtdc.codegen.export import export_controller
from symtdc.codegen.host import (
    DOUBLE_RTOL,
    ERROR,
    HostController,
    Tally,
    check_trajectory,
    compare_once,
)
from symtdc.codegen.options import ExportOptions
from symtdc.codegen.replay import record
from symtdc.controllers import CONTROLLER_NAMES, build_controller
from symtdc.models import build_model

pytestmark = pytest.mark.toolchain

BUILDS = [(n, r, b) for n in CONTROLLER_NAMES for r in ("double", "float") for b in (False, True)]
_CACHE: dict[tuple[str, str, bool], HostController] = {}


SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
FEW = settings(SETTINGS, max_examples=15)


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """Every controller, double and float, runtime and baked gains, built once."""
    require_host_gcc()

    def get(name: str, real: str, bake: bool) -> HostController:
        key = (name, real, bake)
        if key not in _CACHE:
            folder = tmp_path_factory.mktemp(f"{name}-{real}-{bake}")
            ex = export_controller(
                build_controller(name), folder, ExportOptions(real=real, bake_gains=bake)
            )
            _CACHE[key] = HostController(ex)
        return _CACHE[key]

    return get


values = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False, width=32)
scales = st.floats(min_value=0.5, max_value=2.0, allow_nan=False)


def _inputs(data, c):  # type: ignore[no-untyped-def]
    z = data.draw(arrays(np.float64, c.z_layout.size, elements=values))
    y = data.draw(arrays(np.float64, c.y_layout.size, elements=values))
    r = data.draw(arrays(np.float64, c.r_layout.size, elements=values))
    k = data.draw(arrays(np.float64, c.p_layout.size, elements=scales))
    return z, y, r, c.p * k


@pytest.mark.parametrize(("name", "bake"), [(n, b) for n in CONTROLLER_NAMES for b in (0, 1)])
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_double_c_matches_the_function_within_1e12(builds, name, bake, data):
    h = builds(name, "double", bool(bake))
    c = h.export.controller
    z, y, r, p = _inputs(data, c)
    p = c.p if bake else p
    res = h.step(z, y, r, p)
    tau, zn = (np.asarray(a, dtype=float).ravel() for a in c.step(z, y, r, p))
    assert res.code == ERROR["OK"]
    for got, want in ((res.tau, tau), (res.z, zn)):
        scale = max(1.0, float(np.abs(want).max(initial=0.0)))
        np.testing.assert_allclose(got, want, rtol=DOUBLE_RTOL, atol=DOUBLE_RTOL * scale)


@pytest.mark.parametrize(("name", "bake"), [(n, b) for n in CONTROLLER_NAMES for b in (0, 1)])
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_float_c_is_within_its_rounding_analysis(builds, name, bake, data):
    h = builds(name, "float", bool(bake))
    c = h.export.controller
    z, y, r, p = _inputs(data, c)
    tally = Tally()
    assert compare_once(h, z, y, r, c.p if bake else p, tally) == []
    # the comparison was made (or skipped only where float may take another branch)
    assert tally.compared + tally.skipped_uncertain == 1


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@pytest.mark.parametrize("real", ["double", "float"])
def test_recorded_closed_loop_step_by_step(builds, name, real, printed):
    h = builds(name, real, False)
    rec = record(h.export.controller, printed, samples=300)
    tally = Tally()
    assert check_trajectory(h, rec, tally) == []
    assert tally.compared + tally.skipped_uncertain == rec.samples


@pytest.mark.parametrize(("name", "real", "bake"), BUILDS)
@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    data=st.data(),
    role=st.sampled_from(["z", "y", "r", "p"]),
    bad=st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_nonfinite_input_gives_an_error_and_writes_nothing(
    builds, name, real, bake, data, role, bad
):
    h = builds(name, real, bake)
    c = h.export.controller
    z, y, r, p = _inputs(data, c)
    args = {"z": z, "y": y, "r": r, "p": c.p.copy() if bake else p}
    if bake and role == "p":
        role = "y"  # baked gains are not an input
    idx = data.draw(st.integers(0, max(args[role].size - 1, 0)))
    if args[role].size == 0:
        return
    args[role][idx] = bad
    sentinel = np.full(c.n, -7.25)
    res = h.step(args["z"], args["y"], args["r"], args["p"], tau_before=sentinel)
    assert res.code == ERROR["ERR_NONFINITE_INPUT"]
    np.testing.assert_array_equal(res.tau, sentinel.astype(h.dtype))
    np.testing.assert_array_equal(res.z, args["z"].astype(h.dtype))


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_nonfinite_output_returns_an_error_and_keeps_the_state(builds, name):
    """Inputs huge enough that float overflows: the step refuses, state untouched."""
    h = builds(name, "float", False)
    c = h.export.controller
    z = np.full(c.z_layout.size, 3e38)
    y = np.full(c.y_layout.size, -3e38)
    r = np.full(c.r_layout.size, 3e38)
    tau, zn = (np.asarray(a, dtype=float) for a in c.step(z, y, r, c.p))
    sentinel = np.full(c.n, 1.5)
    res = h.step(z, y, r, c.p, tau_before=sentinel)
    with np.errstate(over="ignore"):
        finite_in_float = np.isfinite(np.float32(np.r_[tau.ravel(), zn.ravel()])).all()
    if finite_in_float:  # pragma: no cover - these inputs overflow every law here
        pytest.fail("inputs did not overflow; pick larger ones")
    assert res.code == ERROR["ERR_NONFINITE_OUTPUT"]
    np.testing.assert_array_equal(res.tau, sentinel.astype(np.float32))
    np.testing.assert_array_equal(res.z, z.astype(np.float32))


@pytest.mark.parametrize(("name", "real", "bake"), BUILDS)
def test_init_params_and_null(builds, name, real, bake):
    h = builds(name, real, bake)
    c = h.export.controller
    dt = h.dtype
    np.testing.assert_array_equal(h.init(), c.z0().astype(dt))
    np.testing.assert_array_equal(h.params_default(), c.p.astype(dt))
    z, y, r = np.zeros(c.z_layout.size), np.zeros(c.y_layout.size), np.zeros(c.r_layout.size)
    res = h.step(z, y, r, c.p, p_null=True)
    assert res.code == (ERROR["OK"] if bake else ERROR["ERR_NULL"])


def test_a_corrupted_kernel_is_caught(tmp_path):
    """The comparison can fail: one changed operation in the float kernel is found."""
    require_host_gcc()
    c = build_controller("tdc")
    ex = export_controller(c, tmp_path, ExportOptions(real="float"))
    src = ex.files["kernel_source"].read_text()
    assert "a0=(a0-a2);" in src.replace(" ", "") or "(a0-a2)" in src
    ex.files["kernel_source"].write_text(src.replace("-a2)", "+a2)", 1))
    h = HostController(ex)
    rng = np.random.default_rng(0)
    bad = [
        compare_once(h, rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), c.p)
        for _ in range(5)
    ]
    assert all(bad)


def test_makefile_fragment_builds_a_program(tmp_path):
    """A firmware-style Makefile that includes the fragment builds, links and runs."""
    require_host_gcc()
    if shutil.which("make") is None:
        if os.environ.get("CI"):
            pytest.fail("make is required in CI (Debian package make)")
        pytest.skip("toolchain test: make not found (Debian package make)")
    c = build_controller("tdc")
    export_controller(c, tmp_path / "tdc", ExportOptions(real="double"))
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "tdc.h"\n'
        "int main(void) {\n  tdc_state s; tdc_params p; tdc_meas y; tdc_ref r; tdc_out o;\n"
        "  int i, rc;\n  tdc_init(&s); tdc_params_default(&p);\n"
        "  for (i = 0; i < TDC_NY; ++i) y.flat[i] = 0.25 * i;\n"
        "  for (i = 0; i < TDC_NR; ++i) r.flat[i] = 1.0 - 0.5 * i;\n"
        "  rc = tdc_step(&s, &p, &y, &r, &o);\n"
        '  printf("%d %.17g %.17g\\n", rc, o.named.tau[0], o.named.tau[1]);\n  return 0;\n}\n'
    )
    (tmp_path / "Makefile").write_text(
        "include tdc/tdc.mk\nCFLAGS += $(TDC_CFLAGS)\n"
        "app: main.c $(TDC_SRCS)\n\t$(CC) $(CFLAGS) -o $@ $^ $(TDC_LDLIBS)\n"
    )
    subprocess.run(["make", "-s", "app"], cwd=tmp_path, check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "app")], check=True, capture_output=True, text=True)
    rc, t1, t2 = out.stdout.split()
    y = 0.25 * np.arange(6)
    r = 1.0 - 0.5 * np.arange(6)
    tau = np.asarray(c.step(c.z0(), y, r, c.p)[0]).ravel()
    assert int(rc) == 0
    np.testing.assert_allclose([float(t1), float(t2)], tau, rtol=1e-15)


def test_header_is_valid_cpp(tmp_path):
    """extern "C" guards: a C++ file can include the header and call the API."""
    require_host_gcc()
    gxx = shutil.which("g++")
    if gxx is None:
        if os.environ.get("CI"):
            pytest.fail("g++ is required in CI (Debian package g++)")
        pytest.skip("toolchain test: g++ not found (Debian package g++)")
    export_controller(build_controller("velocity-free"), tmp_path, ExportOptions())
    cpp = tmp_path / "use.cpp"
    cpp.write_text(
        '#include "velocity_free.h"\nint f(velocity_free_state* s) '
        "{ velocity_free_init(s); return VELOCITY_FREE_OK; }\n"
    )
    proc = subprocess.run(
        [gxx, "-Wall", "-Wextra", "-Werror", "-fsyntax-only", f"-I{tmp_path}", str(cpp)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr


def test_lagrange_three_links(tmp_path):
    """Not only the paper's 2-link arm: a 3-joint controller exports and verifies."""
    require_host_gcc()
    c = build_controller("tdc", n=3, measurement="difference", delay_steps=2)
    assert any(f.cols > 1 for f in c.z_layout.fields)  # matrix fields in z
    h = HostController(export_controller(c, tmp_path, ExportOptions(real="float")))
    rec = record(c, build_model("lagrange", 3), samples=200)
    tally = Tally()
    assert check_trajectory(h, rec, tally) == []
    assert tally.compared == rec.samples
