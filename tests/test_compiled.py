"""Compiled horizons and their cache; chunked runs and decimated logging."""

from __future__ import annotations

import json

import numpy as np
import pytest

from symtdc.experiment import Experiment
from symtdc.simulation import MetricAccumulator, SimSettings, compute_metrics, simulate
from symtdc.simulation.compiled import compile_function
from symtdc.simulation.loop import build_closed_loop


def _built(controller="velocity-free", **kw):
    exp = Experiment.from_fields(controller=controller, time=1.0, **kw)
    return exp.build()


@pytest.mark.toolchain
@pytest.mark.parametrize("controller", ["tdc", "velocity-free"])
def test_compiled_equals_interpreted(gcc, tmp_path, controller):
    ctrl, model, res = _built(controller)
    a = simulate(ctrl, model, res.params, res.settings, res.reference)
    s = SimSettings(time=1.0, compiled=True)
    b = simulate(ctrl, model, res.params, s, res.reference, cache=str(tmp_path))
    # the same operations in the same order: round-off level (in practice identical)
    for key in ("q", "dq", "tau"):
        np.testing.assert_allclose(b[key], a[key], rtol=1e-12, atol=1e-12)


@pytest.mark.toolchain
def test_cache_hits_on_the_second_run_with_other_gains_and_reference(gcc, tmp_path):
    ctrl, model, res = _built()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    first = compile_function(loop.step.mapaccum("chunk", 100), tmp_path)
    assert not first.cache_hit
    # other gains, another reference, another initial state: the same structure
    exp2 = Experiment.from_fields(
        controller="velocity-free", time=1.0, sets={"beta": (10.0,)},
        reference="0.5*sin(pi*t); cos(t)", q0=(0.5, 1.0),
    )  # fmt: skip
    ctrl2, model2, res2 = exp2.build()
    loop2 = build_closed_loop(ctrl2, model2, res2.reference, res2.settings)
    second = compile_function(loop2.step.mapaccum("chunk", 100), tmp_path)
    assert second.cache_hit and second.key == first.key


@pytest.mark.toolchain
def test_corrupt_or_stale_entry_is_rebuilt_not_loaded(gcc, tmp_path):
    ctrl, model, res = _built("tdc")
    fn = build_closed_loop(ctrl, model, res.reference, res.settings).step.mapaccum("c", 10)
    first = compile_function(fn, tmp_path)
    lib = next(first.path.glob("*.so"))
    # corrupt it on disk (a new file in its place: the loaded one stays mapped intact)
    bad = lib.with_suffix(".tmp")
    bad.write_bytes(b"not a library")
    bad.replace(lib)
    again = compile_function(fn, tmp_path)
    assert not again.cache_hit
    manifest = json.loads((again.path / "manifest.json").read_text())
    manifest["library_sha256"] = "0" * 64  # stale manifest
    (again.path / "manifest.json").write_text(json.dumps(manifest))
    third = compile_function(fn, tmp_path)
    assert not third.cache_hit
    (third.path / "manifest.json").unlink()  # missing manifest
    assert not compile_function(fn, tmp_path).cache_hit
    assert compile_function(fn, tmp_path).cache_hit


@pytest.mark.toolchain
@pytest.mark.parametrize(
    "manifest",
    ['{"key": 5, "library": ["x"]}', '{"library": 7}', "[]", '{"key": "k", "library": "../x"}'],
)
def test_a_manifest_of_the_wrong_shape_is_rebuilt(gcc, tmp_path, manifest):
    ctrl, model, res = _built("tdc")
    fn = build_closed_loop(ctrl, model, res.reference, res.settings).step.mapaccum("c", 10)
    first = compile_function(fn, tmp_path)
    (first.path / "manifest.json").write_text(manifest)  # valid JSON, wrong shape
    again = compile_function(fn, tmp_path)
    assert not again.cache_hit
    assert json.loads((again.path / "manifest.json").read_text())["key"] == first.key
    assert compile_function(fn, tmp_path).cache_hit


def test_chunking_does_not_change_the_run():
    ctrl, model, res = _built(noise_std=1e-3)
    a = simulate(ctrl, model, res.params, SimSettings(time=1.0, noise_std=1e-3), res.reference)
    b = simulate(
        ctrl, model, res.params, SimSettings(time=1.0, noise_std=1e-3, chunk=137), res.reference
    )
    np.testing.assert_array_equal(a["q_meas"], b["q_meas"])  # the noise is per sample
    np.testing.assert_array_equal(a["tau"], b["tau"])


def test_decimated_log_keeps_every_mth_sample_and_full_metrics():
    ctrl, model, res = _built("tdc")
    full = simulate(ctrl, model, res.params, SimSettings(time=1.0), res.reference)
    dec = simulate(
        ctrl, model, res.params, SimSettings(time=1.0, log_every=7, chunk=100), res.reference
    )
    np.testing.assert_array_equal(dec["q"], full["q"][::7])
    np.testing.assert_allclose(dec.t, full.t[::7])
    for k, v in full.metrics.items():
        np.testing.assert_allclose(dec.metrics[k], v, rtol=1e-12)


def test_metric_accumulator_equals_compute_metrics():
    rng = np.random.default_rng(3)
    e, tau = rng.normal(size=(250, 3)), rng.normal(size=(250, 3))
    acc = MetricAccumulator(3)
    for a in range(0, 250, 40):
        acc.add(e[a : a + 40], tau[a : a + 40])
    ref = compute_metrics(e, tau)
    for k, v in ref.items():
        np.testing.assert_allclose(acc.metrics()[k], v, rtol=1e-12)


@pytest.mark.toolchain
def test_the_c_loop_equals_mapaccum_and_hits_the_cache(gcc, tmp_path):
    # the compiled run's C loop writes the trace of each sample and the state after the
    # last: the same as CasADi's mapaccum of the step; another experiment of the same
    # structure (other gains) loads the same library
    from symtdc.simulation.result import initial
    from symtdc.simulation.run import CompiledLoop

    ctrl, model, res = _built(compiled=True)
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    run = CompiledLoop.build(loop, res.params, str(tmp_path))
    s0, U = loop.initial_state(res.params), np.asfortranarray(loop.inputs(slice(0, 300)))
    s, Y = s0.copy(), np.empty((loop.trace.size, 300))
    limit = np.array([res.settings.divergence_limit])
    assert run.driver.run(s, U, ctrl.p, res.params.pack(), limit, initial(ctrl.n), Y) == 300
    S2, Y2 = (np.asarray(a) for a in loop.step.mapaccum("m", 300)(s0, U, ctrl.p, res.params.pack()))
    np.testing.assert_allclose(s, S2[:, -1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Y, Y2, rtol=1e-12, atol=1e-12)
    other = Experiment.from_fields(
        controller="velocity-free", time=1.0, sets={"k1": (1e-3,)}, compiled=True
    ).build()
    loop2 = build_closed_loop(other[0], other[1], other[2].reference, other[2].settings)
    again = CompiledLoop.build(loop2, other[2].params, str(tmp_path))
    assert again.key == run.key and again.entry == run.entry
    assert len(list(tmp_path.glob("??/*/manifest.json"))) == 1


@pytest.mark.toolchain
@pytest.mark.parametrize(
    ("controller", "kw"),
    [
        ("tdc", {"model": "lagrange", "time": 0.05}),  # diverges at t = 6 ms
        ("velocity-free", {"noise_std": 1e-4, "encoder_counts": 4096}),
    ],
)
def test_compiled_run_keeps_the_metrics_divergence_and_decimation_in_c(
    gcc, tmp_path, controller, kw
):
    # the compiled path accumulates metrics, tests divergence and decimates the log in its
    # C loop; the interpreted path does all three in numpy: same results, same partial run
    from symtdc.errors import DivergenceError

    def run(**extra):
        exp = Experiment.from_fields(controller=controller, **{"time": 0.5, **kw, **extra})
        try:
            return exp.run(cache=str(tmp_path))
        except DivergenceError as exc:
            return exc.result

    for every, chunk in ((1, 1000), (3, 7), (10, 64)):
        vm = run(log_every=every, chunk=chunk)
        c = run(log_every=every, chunk=chunk, compiled=True)
        assert c.diverged_at == vm.diverged_at
        assert c.t.size == vm.t.size
        np.testing.assert_allclose(c.t, vm.t, rtol=0, atol=0)
        for key in ("q", "tau", "q_meas"):
            np.testing.assert_allclose(c[key], vm[key], rtol=1e-12, atol=1e-12)
        for key, v in vm.metrics.items():
            np.testing.assert_allclose(c.metrics[key], v, rtol=1e-12, atol=1e-15)
    assert (vm.diverged_at is not None) == (kw.get("model") == "lagrange")


def test_each_result_owns_its_settings_record(gcc, tmp_path):
    # the settings record is memoised per structure and copied into every result: what a
    # caller does to one result's record must not reach the next result
    ctrl, model, res = Experiment.from_fields(time=0.05, compiled=True).build()

    def run():
        return simulate(ctrl, model, res.params, res.settings, res.reference, cache=str(tmp_path))

    first = run()
    pristine = json.dumps(first.settings, sort_keys=True)

    def scribble(v):
        if isinstance(v, dict):
            for k in list(v):
                v[k] = scribble(v[k])
            v["scribbled"] = True
            return v
        if isinstance(v, list):
            v.append("scribbled")
            return [scribble(x) for x in v]
        return "scribbled"

    scribble(first.settings)
    assert json.dumps(run().settings, sort_keys=True) == pristine


@pytest.mark.toolchain
def test_the_run_loop_without_a_trace_keeps_state_and_metrics_bit_for_bit(gcc, tmp_path):
    # a sweep passes no trace buffer and the step then skips writing the trace; the state
    # and the running metrics must not depend on it (noise and quantization on: every
    # branch of the measurement runs)
    from symtdc.simulation.result import initial
    from symtdc.simulation.run import native_loop  # what a batch runs, case after case

    ctrl, model, res = _built(noise_std=1e-4, encoder_counts=4096, compiled=True)
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    native = native_loop(loop, str(tmp_path))
    s0, p, th = loop.initial_state(res.params), ctrl.p.copy(), res.params.pack()
    U = np.asfortranarray(loop.inputs(slice(0, res.settings.samples)))
    limit = np.array([res.settings.divergence_limit])
    runs = []
    for keep in (True, False):
        s, acc = s0.copy(), initial(ctrl.n)
        Y = np.full((loop.trace.size, U.shape[1]), np.nan) if keep else None
        done = native.run(s, U, p, th, limit, acc, Y)
        runs.append((done, s.tobytes(), acc.tobytes(), Y))
    assert runs[0][:3] == runs[1][:3]
    assert runs[0][0] == U.shape[1] and np.isfinite(runs[0][3]).all()


@pytest.mark.toolchain
def test_generated_helpers_are_static_inline(gcc, tmp_path):
    # exported from a -fPIC library, casadi_sign & co. would be calls (about 10 % of the
    # instructions of a compiled run, docs/performance.md); the cached C must keep them
    # static inline, and the option is part of the cache key
    from symtdc.simulation.compiled import CODEGEN_OPTIONS, CompilerOptions, cache_key

    ctrl, model, res = _built()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    got = compile_function(loop.step, tmp_path)
    source = (got.path / f"{loop.step.name()}.c").read_text()
    assert "static inline casadi_real casadi_sign(" in source
    assert "\ncasadi_real casadi_sign(" not in source
    key = cache_key(loop.step, CompilerOptions())
    saved = dict(CODEGEN_OPTIONS)
    try:
        CODEGEN_OPTIONS["inline_aux"] = False
        assert cache_key(loop.step, CompilerOptions()) != key
    finally:
        CODEGEN_OPTIONS.clear()
        CODEGEN_OPTIONS.update(saved)


def test_the_run_driver_template_renders_the_c_the_python_text_gave():
    # the driver's C moved from a Python string to templates/run_driver.c.j2; what it
    # renders is part of the library's cache key, so it must be the same bytes: the
    # SHA-256 below is of the text the old code generated for this Function
    import hashlib

    import casadi as ca

    from symtdc.simulation.compiled import run_driver

    sizes = (("s", 7), ("u", 12), ("p", 5), ("theta", 9), ("acc", 11), ("limit", 1))
    ins = [ca.SX.sym(name, k) for name, k in sizes]
    outs = [ins[0] * 2, ca.vertcat(ins[1], ins[0][:2]), ins[4] + 1, ins[5]]
    observed = ca.Function("observed_step", ins, outs)
    text = run_driver(observed)
    assert text.startswith("#define SYMTDC_SZ_ARG 6\n#define SYMTDC_SZ_RES 4\n")
    assert "#define SYMTDC_NY 14\n#define SYMTDC_NACC 11\n" in text
    # one comment changed since: observed_step moved from simulation.observed to .loop
    as_before = text.replace("(symtdc.simulation.loop).", "(symtdc.simulation.observed).")
    assert hashlib.sha256(as_before.encode()).hexdigest() == (
        "76eccf4396973da8ced74aa1c7511d9621f2fb16fd548d34fe5453b732bbe24a"
    )


def test_no_python_file_of_the_simulation_holds_c_preprocessor_text():
    from pathlib import Path

    import symtdc.simulation

    for path in Path(symtdc.simulation.__file__).parent.glob("*.py"):
        text = path.read_text()
        assert "#include" not in text and "#define" not in text, path.name
