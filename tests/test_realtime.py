"""symtdc.realtime: the codegen C called from Python, against two independent paths.

* the CasADi step Function (1,000 random samples, 1e-12 relative in double, as
  ``codegen --verify`` judges the C, docs/codegen.md), stepped along its own state;
* the ``codegen --target host`` build of the same controller (its own export folder and
  library, called through ``symtdc.codegen.host.HostController``), stepped along its own
  trajectory: every tau and state bit for bit, double and float.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from codegen_support import require_host_gcc

from symtdc.codegen.export import export_controller
from symtdc.codegen.host import HostController
from symtdc.codegen.options import default_measurement
from symtdc.controllers import CONTROLLER_NAMES
from symtdc.experiment import Experiment
from symtdc.realtime import (
    RealtimeBatch,
    RealtimeController,
    RealtimeInputError,
    RealtimeStepError,
)
from symtdc.realtime.build import python_headers

pytestmark = pytest.mark.toolchain

STEPS = 1000
#: the ranges of codegen's random verification (symtdc.codegen.host.RANDOM_SCALE)
SCALE = 3.0
DOUBLE_RTOL = 1e-12
#: every row of the table runs in CI; two of them in the default suite
FAST = ("tdc", "velocity-free")
ROWS = [pytest.param(n, marks=() if n in FAST else pytest.mark.slow) for n in CONTROLLER_NAMES]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    require_host_gcc()
    return tmp_path_factory.mktemp("rt-cache")


def _experiment(name: str, **kw) -> Experiment:
    return Experiment.from_fields(controller=name, measurement=default_measurement(name), **kw)


def _inputs(ctrl, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Y = rng.uniform(-SCALE, SCALE, (steps, ctrl.y_layout.size))
    R = rng.uniform(-SCALE, SCALE, (steps, ctrl.r_layout.size))
    return Y, R


def _bits(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    return a.view(np.uint32 if a.dtype == np.float32 else np.uint64)


def _against_casadi(ctrl: RealtimeController, steps: int = STEPS, seed: int = 0) -> int:
    """Step the C and the Function side by side, each along its own state from z0 (the
    C's in C, the Function's in Python); returns the steps compared."""
    f, p = ctrl.controller.step, ctrl.controller.p
    Y, R = _inputs(ctrl, steps, seed)
    ctrl.reset()
    z = ctrl.controller.z0()
    np.testing.assert_array_equal(ctrl.state, z)
    worst = 0.0
    for y, r in zip(Y, R, strict=True):
        tau = ctrl.step(y, r)
        want_tau, want_z = (np.asarray(a, dtype=float).ravel() for a in f(z, y, r, p))
        z = want_z
        for got, want in ((tau, want_tau), (ctrl.state, want_z)):
            scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
            err = np.abs(got - want)
            worst = max(worst, float(err.max(initial=0.0)) / scale)
            assert np.all(err <= DOUBLE_RTOL * np.maximum(np.abs(want), scale)), (err, want)
    assert worst <= DOUBLE_RTOL
    return steps


def _against_host(ctrl: RealtimeController, tmp_path, seed: int = 1) -> None:
    """The codegen host build, stepped along its own trajectory: the same bits."""
    export = export_controller(ctrl.controller, tmp_path / "export", ctrl.options)
    host = HostController(export, build_dir=tmp_path / "build")
    Y, R = _inputs(ctrl, STEPS, seed)
    ctrl.reset()
    z = host.init()
    np.testing.assert_array_equal(_bits(ctrl.state), _bits(z))
    for y, r in zip(Y, R, strict=True):
        res = host.step(z, y, r)
        assert res.ok
        tau = ctrl.step(y, r)
        assert tau.dtype == host.dtype
        np.testing.assert_array_equal(_bits(tau), _bits(res.tau))
        np.testing.assert_array_equal(_bits(ctrl.state), _bits(res.z))
        z = res.z


@pytest.mark.parametrize("name", ROWS)
def test_every_row_equals_the_casadi_step_and_the_host_build(name, cache, tmp_path):
    ctrl = RealtimeController.from_experiment(_experiment(name), cache=cache)
    assert ctrl.y_layout == ctrl.controller.y_layout
    assert ctrl.r_layout.names == ("qd", "dqd", "ddqd")
    assert _against_casadi(ctrl) == STEPS
    _against_host(ctrl, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tdc", "velocity-free"])
def test_panda_equals_the_casadi_step_and_the_host_build(name, cache, tmp_path):
    ctrl = RealtimeController.from_experiment(_experiment(name, robot="panda"), cache=cache)
    assert ctrl.n == 7
    _against_casadi(ctrl)
    _against_host(ctrl, tmp_path)


@pytest.mark.parametrize(
    "options",
    [
        {"real": "float"},
        pytest.param({"real": "float", "math": "libm"}, marks=pytest.mark.slow),
        pytest.param({"bake_gains": True}, marks=pytest.mark.slow),
        pytest.param({"real": "float", "bake_gains": True}, marks=pytest.mark.slow),
    ],
)
def test_float_and_baked_builds_equal_codegens_host_build(options, cache, tmp_path):
    exp = _experiment("velocity-free")
    ctrl = RealtimeController.from_experiment(exp, cache=cache, **options)
    if options.get("real") == "float":
        assert ctrl.dtype == np.float32
    _against_host(ctrl, tmp_path)


def test_ctypes_backend_gives_the_same_bits(cache):
    exp = _experiment("velocity-free")
    ext = RealtimeController.from_experiment(exp, cache=cache)
    ct = RealtimeController.from_experiment(exp, cache=cache, backend="ctypes")
    assert ct.backend == "ctypes"
    if os.environ.get("CI"):  # CI installs python3-dev: the extension is tested there
        assert python_headers() is not None, "CI: Python.h missing (install python3-dev)"
    assert ext.backend == ("extension" if python_headers() else "ctypes")
    Y, R = _inputs(ext, 200, 3)
    for y, r in zip(Y, R, strict=True):
        np.testing.assert_array_equal(_bits(ext.step(y, r)), _bits(ct.step(y, r)))
    np.testing.assert_array_equal(_bits(ext.state), _bits(ct.state))


@pytest.mark.parametrize("backend", ["auto", "ctypes"])
def test_batch_equals_independent_controllers(backend, cache):
    exp = _experiment("tdc")
    K = 4
    singles = [
        RealtimeController.from_experiment(exp, cache=cache, backend=backend) for _ in range(K)
    ]
    gains = singles[0].p * np.linspace(0.5, 2.0, K)[:, None]  # one gain vector per row
    for s, g in zip(singles, gains, strict=True):
        s.p = g
    batch = singles[0].batch(K)
    assert isinstance(batch, RealtimeBatch) and batch.K == K
    np.testing.assert_array_equal(batch.p, np.tile(singles[0].controller.p, (K, 1)))
    batch.p = gains
    rng = np.random.default_rng(5)
    for _ in range(100):
        Y = rng.uniform(-SCALE, SCALE, (K, batch.y_layout.size))
        R = rng.uniform(-SCALE, SCALE, (K, batch.r_layout.size))
        tau = batch.step(Y, R)
        assert tau.shape == (K, batch.n)
        want = np.stack([s.step(y, r) for s, y, r in zip(singles, Y, R, strict=True)])
        np.testing.assert_array_equal(_bits(tau), _bits(want))
    np.testing.assert_array_equal(batch.state, np.stack([s.state for s in singles]))
    batch.reset()
    np.testing.assert_array_equal(batch.state, np.zeros((K, batch.z_layout.size)))


@pytest.mark.parametrize("backend", ["auto", "ctypes"])
def test_bad_samples_are_refused_and_leave_the_state(backend, cache):
    ctrl = RealtimeController.from_experiment(_experiment("tdc"), cache=cache, backend=backend)
    ny, nr = ctrl.y_layout.size, ctrl.r_layout.size
    ctrl.step(np.ones(ny), 2 * np.ones(nr))
    before = ctrl.state
    assert np.any(before)
    with pytest.raises(RealtimeInputError, match=rf"y: expected shape \({ny},\)"):
        ctrl.step(np.ones(ny + 1), np.ones(nr))
    with pytest.raises(ValueError, match="r: expected shape"):
        ctrl.step(np.ones(ny), np.ones((1, nr)))
    y = np.ones(ny)
    y[1] = np.nan
    with pytest.raises(RealtimeStepError, match="ERR_NONFINITE_INPUT") as info:
        ctrl.step(y, np.ones(nr))
    assert info.value.code == 2 and ctrl.last_code == 2
    np.testing.assert_array_equal(ctrl.state, before)
    out = np.zeros(ctrl.n)
    assert ctrl.step([1.0] * ny, [1.0] * nr, out=out) is out  # lists convert; out in place
    with pytest.raises(RealtimeInputError, match="out"):
        ctrl.step(np.ones(ny), np.ones(nr), out=np.zeros(ctrl.n, np.float32))
    batch = ctrl.batch(3, nan_on_error=True)
    Y = np.ones((3, ny))
    Y[1, 0] = np.inf
    tau = batch.step(Y, 2 * np.ones((3, nr)))
    assert np.isnan(tau[1]).all() and np.isfinite(tau[[0, 2]]).all()
    np.testing.assert_array_equal(batch.codes, [0, 2, 0])
    np.testing.assert_array_equal(batch.state[1], ctrl.z0)
    strict = ctrl.batch(3)
    with pytest.raises(RealtimeStepError, match="controller 1 of the batch") as info:
        strict.step(Y, 2 * np.ones((3, nr)))
    assert info.value.row == 1
    assert np.any(strict.state[2])  # the other rows were stepped


def test_reset_and_state(cache):
    ctrl = RealtimeController.from_experiment(_experiment("velocity-free"), cache=cache)
    ctrl.step(np.ones(ctrl.y_layout.size), 2 * np.ones(ctrl.r_layout.size))
    assert not np.array_equal(ctrl.state, ctrl.z0)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.state, ctrl.controller.z0())
    z = np.arange(ctrl.z_layout.size, dtype=float)
    ctrl.state = z
    np.testing.assert_array_equal(ctrl.state, z)
    with pytest.raises(RealtimeInputError):
        ctrl.state = z[:-1]


def test_cache_hit_and_a_corrupt_library_rebuilt(cache):
    exp = _experiment("tdc", sets={"KP": [150.0, 150.0]})
    first = RealtimeController.from_experiment(exp, cache=cache)
    entry = first.loaded.path
    manifest = json.loads((entry / "manifest.json").read_text())
    assert manifest["key"] == entry.name and manifest["backend"] == first.backend
    assert entry.parent.parent == cache
    from symtdc.simulation import compiled

    compiled._LOADED.clear()  # as a new process would
    again = RealtimeController.from_experiment(exp, cache=cache)
    assert again.loaded.cache_hit and again.loaded.path == entry
    lib = entry / manifest["library"]
    corrupt = lib.read_bytes()[:-16] + b"\0" * 16
    lib.unlink()  # a new file: the loaded one stays mapped in this process
    lib.write_bytes(corrupt)
    compiled._LOADED.clear()
    rebuilt = RealtimeController.from_experiment(exp, cache=cache)
    assert not rebuilt.loaded.cache_hit
    _against_casadi(rebuilt, steps=50)
    other = RealtimeController.from_experiment(_experiment("tdc"), cache=cache)
    assert other.loaded.path != entry  # other gains, other C (the default p), other key


def test_from_gains_is_the_experiment_with_that_file(cache, tmp_path):
    from symtdc.gains_io import write_gains

    exp = _experiment("velocity-free", sets={"KS": [12.0, 9.0]})
    ctrl, _, res = exp.build()
    path = tmp_path / "gains.json"
    write_gains(path, "velocity-free", res.gains)
    rt = RealtimeController.from_gains(path, cache=cache, real="float")
    assert rt.controller.name == "velocity-free" and rt.options.real == "float"
    assert rt.y_layout.names == ("q",)  # codegen's default measurement for velocity-free
    np.testing.assert_allclose(rt.p, ctrl.p.astype(np.float32))
    with pytest.raises(TypeError, match="unexpected keyword"):
        RealtimeController.from_gains(path, cache=cache, no_such_option=1)


def test_bench_targets_judge_the_step_and_the_ratio():
    from symtdc.benchmark.targets import targets

    row = {
        "label": "paper arm", "controller": "tdc", "backend": "extension",
        "step_s": 1.5e-6, "step_cpu_s": 1.0e-6, "casadi_s": 90e-6, "casadi_cpu_s": 80e-6,
        "to_casadi_cpu": 1.0 / 80.0, "limit_s": 2e-6,
    }  # fmt: skip
    slow = {**row, "step_cpu_s": 5e-6, "to_casadi_cpu": 5.0 / 80.0}
    rows = targets({"realtime": {"rows": [row, slow], "casadi_fraction": 1 / 20}})
    assert [t.met for t in rows] == [True, True, False, False]
    assert rows[0].ratio == pytest.approx(0.5) and rows[1].ratio == pytest.approx(0.25)
    assert rows[2].ratio == pytest.approx(2.5) and rows[3].ratio == pytest.approx(1.25)
    assert "1/80" in rows[1].measured and "1/16" in rows[3].measured


def test_bad_options_are_refused_before_any_build(monkeypatch):
    from symtdc.errors import SymtdcInputError

    def no_build(*_a, **_k):
        raise AssertionError("built before the options were checked")

    monkeypatch.setattr(Experiment, "build", no_build)
    exp = _experiment("tdc")
    with pytest.raises(SymtdcInputError, match="backend: unknown 'cffi'"):
        RealtimeController.from_experiment(exp, backend="cffi")
    with pytest.raises(SymtdcInputError, match="real: unknown 'half'"):
        RealtimeController.from_experiment(exp, real="half")
    with pytest.raises(SymtdcInputError, match="math: only float builds"):
        RealtimeController.from_experiment(exp, math="libm")
    with pytest.raises(TypeError, match=r"expected a symtdc\.experiment\.Experiment"):
        RealtimeController.from_experiment({"controller": "tdc"})


def test_a_failed_build_names_its_kept_log(cache, monkeypatch, tmp_path):
    from symtdc.codegen.errors import BuildError
    from symtdc.realtime import build

    if python_headers() is None and not os.environ.get("CI"):
        pytest.skip("Python.h not installed (python3-dev): the extension cannot be built")
    monkeypatch.setattr(build, "BINDING_FLAGS", (*build.BINDING_FLAGS, "-DRT_NTAU=oops"))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(BuildError, match=r"full output in \S+-build\.log") as info:
        RealtimeController.from_experiment(_experiment("tdc"), cache=cache, backend="extension")
    log = str(info.value).rsplit("full output in ", 1)[1]
    assert "binding.c" in open(log).read()
    assert list(tmp_path.iterdir()) == []  # nothing written where the user stands
