"""The portable float math against double precision: the bounds codegen.portable states
(and codegen.rounding assumes) hold, measured in units in the last place."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from codegen_support import require_host_gcc
from hypothesis import given, settings
from hypothesis import strategies as st

from symtdc.codegen import flags
from symtdc.codegen.host import build_shared
from symtdc.codegen.portable import PORTABLE_BOUNDS, portable_source

pytestmark = pytest.mark.toolchain

EPS = 2.0**-23
TINY = float(np.finfo(np.float32).tiny)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    require_host_gcc()
    folder = tmp_path_factory.mktemp("portable")
    src = folder / "pm.c"
    body = "#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
    body += portable_source({"exp", "log", "pow", "sin", "cos"})
    for fn in ("exp", "log", "sin", "cos"):
        body += f"float t_{fn}(float x);\nfloat t_{fn}(float x) {{ return symtdc_{fn}f(x); }}\n"
    body += "float t_pow(float x, float y);\n"
    body += "float t_pow(float x, float y) { return symtdc_powf(x, y); }\n"
    src.write_text(body)
    dll = ctypes.CDLL(str(build_shared([src], folder / "pm.so", True, opt=flags.OPT)))
    for fn in ("exp", "log", "sin", "cos"):
        getattr(dll, f"t_{fn}").restype = ctypes.c_float
        getattr(dll, f"t_{fn}").argtypes = [ctypes.c_float]
    dll.t_pow.restype = ctypes.c_float
    dll.t_pow.argtypes = [ctypes.c_float, ctypes.c_float]
    return dll


def _ulp(x: float) -> float:
    """ulp of the float nearest to x (at least that of the smallest normal)."""
    return float(np.spacing(np.float32(max(abs(x), TINY))))


def _within(name: str, got: float, exact: float, growth_arg: float = 0.0) -> bool:
    b = PORTABLE_BOUNDS[name]
    allowed = (b.ulps + b.growth * growth_arg) * _ulp(exact) + b.absolute * EPS
    return abs(got - exact) <= allowed


def floats32(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats in [lo, hi] that are exactly single precision."""
    return st.floats(float(np.float32(lo)), float(np.float32(hi)), width=32)


@settings(max_examples=400, deadline=None)
@given(x=floats32(-103.0, 88.7))
def test_expf(lib, x):
    exact = math.exp(x)
    if exact < TINY:  # subnormal results: absolute error below the smallest normal
        assert abs(lib.t_exp(x) - exact) <= TINY
    else:
        assert _within("exp", lib.t_exp(x), exact)


@settings(max_examples=400, deadline=None)
@given(x=floats32(1e-45, 3.4e38))
def test_logf(lib, x):
    assert _within("log", lib.t_log(x), math.log(x))


@settings(max_examples=400, deadline=None)
@given(x=floats32(-6000.0, 6000.0))
def test_sinf_cosf(lib, x):
    assert _within("sin", lib.t_sin(x), math.sin(x))
    assert _within("cos", lib.t_cos(x), math.cos(x))


@settings(max_examples=400, deadline=None)
@given(x=floats32(1e-20, 1e20), y=floats32(-4.0, 4.0))
def test_powf_positive_base(lib, x, y):
    exact = math.pow(x, y)
    if not TINY <= exact <= 3e38:
        return
    assert _within("pow", lib.t_pow(x, y), exact, abs(y * math.log(x)))


def test_dense_sweeps_stay_within_the_bounds(lib):
    """200,000 points per function, seeded, to find the worst case hypothesis might miss."""
    rng = np.random.default_rng(7)
    worst = {}
    cases = {
        "exp": (rng.uniform(-87, 88, 100_000), math.exp),
        "log": (np.exp(rng.uniform(-87, 88, 100_000)), math.log),
        "sin": (rng.uniform(-6000, 6000, 100_000), math.sin),
        "cos": (rng.uniform(-10, 10, 100_000), math.cos),
    }
    for name, (xs, ref) in cases.items():
        fn = getattr(lib, f"t_{name}")
        w = 0.0
        for x in np.float32(xs).astype(float):
            got, exact = fn(x), ref(x)
            assert _within(name, got, exact), (name, x, got, exact)
            w = max(w, abs(got - exact) / _ulp(exact))
        worst[name] = w
    assert worst["exp"] < PORTABLE_BOUNDS["exp"].ulps  # and the bounds are not vacuous:
    assert worst["log"] > 0.25 and worst["exp"] > 0.25  # real rounding was measured


@pytest.mark.parametrize(
    ("x", "y", "want"),
    [
        (-2.0, 3.0, -8.0),
        (-2.0, 2.0, 4.0),
        (0.0, 2.0, 0.0),
        (0.0, -1.0, math.inf),
        (5.0, 0.0, 1.0),
        (1.0, math.nan, 1.0),
        (math.inf, 2.0, math.inf),
        (math.inf, -2.0, 0.0),
    ],
)
def test_powf_special_values(lib, x, y, want):
    assert lib.t_pow(x, y) == pytest.approx(want, rel=1e-6)


@settings(max_examples=100, deadline=None)
@given(x=floats32(0.0, 3.4e38))
def test_powf_half_is_the_correctly_rounded_sqrt(lib, x):
    assert lib.t_pow(x, 0.5) == float(np.sqrt(np.float32(x)))


def test_special_values(lib):
    assert math.isnan(lib.t_pow(-2.0, 0.5))
    assert math.isnan(lib.t_log(-1.0)) and lib.t_log(0.0) == -math.inf
    assert lib.t_exp(100.0) == math.inf and lib.t_exp(-200.0) == 0.0
    assert math.isnan(lib.t_sin(math.inf)) and math.isnan(lib.t_cos(math.nan))
    assert lib.t_log(1.0) == 0.0 and lib.t_exp(0.0) == 1.0 and lib.t_sin(0.0) == 0.0
