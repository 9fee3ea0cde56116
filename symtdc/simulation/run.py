"""Run a closed loop: chunks of the horizon, each one call into CasADi, then post-process.

The horizon is cut into chunks of ``settings.chunk`` samples, each a ``mapaccum`` of the
closed-loop step, interpreted, JIT-compiled or compiled and cached (``settings.jit``,
``settings.compiled``). One chunk Function serves the whole run, so build time does not
grow with the horizon; the run stops at the first chunk that diverges; and with
``settings.log_every`` > 1 only every m-th sample is kept while the metrics still see
every sample, so memory stays bounded on long runs.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from symtdc._outputs import plain
from symtdc.controllers.base import Controller
from symtdc.errors import DimensionError, DivergenceError, RunInterrupted
from symtdc.layout import Layout
from symtdc.limits import check_kept
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.signals import plant_state
from symtdc.simulation.loop import ClosedLoop, SimSettings, build_closed_loop, sample_inputs
from symtdc.simulation.metrics import MetricAccumulator, finalise, initial, metric_layout
from symtdc.simulation.result import SimulationResult

if TYPE_CHECKING:
    from symtdc.simulation.native import NativeLoop


def simulate(
    controller: Controller,
    model: RobotModel,
    params: ArmParams | None = None,
    settings: SimSettings | None = None,
    reference: Reference | None = None,
    p: np.ndarray | None = None,
    z0: np.ndarray | None = None,
    progress: Callable[[str], None] | None = None,
    cache: str | None = None,
) -> SimulationResult:
    """Simulate ``controller`` on ``model`` and return the result.

    Parameters
    ----------
    controller
        Any controller obeying the contract.
    model
        Plant model (its friction law must suit the integrator).
    params
        Plant parameters; the paper's arm for n = 2 by default.
    settings
        Horizon, sample time, integrator, noise ...; defaults: 10 s at h = 1 ms, rk4 x4.
    reference
        Desired trajectory; q_d = sin(2 pi t) on every joint by default.
    p
        Gain vector; the controller's default gains when ``None``.
    z0
        Initial controller memory; zeros when ``None``.
    progress
        Called with short status lines.
    cache
        Directory of compiled code for ``settings.compiled``
        (:mod:`symtdc.simulation.compiled`); the platform's cache by default.

    Raises
    ------
    DivergenceError
        If the state goes non-finite or beyond ``settings.divergence_limit``; its
        ``result`` holds the trajectory up to the first bad sample.
    """
    settings = settings or SimSettings(h=controller.h)
    params = params or ArmParams.default(controller.n)
    reference = reference or Reference.sine(controller.n)
    say = progress or (lambda _msg: None)
    loop = _checked_loop(controller, model, params, settings, reference)
    prep = _prepared(loop, params, z0)
    # a raw gain vector is validated like the gains dataclass it stands for
    pvec = prep.p if p is None else controller.gains.from_p(p).pack()
    s0, theta = prep.s0.copy(), prep.theta
    N = settings.samples
    K = min(settings.chunk, N)
    mode = "compiled" if settings.compiled else ("JIT" if settings.jit else "VM")
    say(f"building a {K}-sample chunk ({mode}) for {N} samples")
    if settings.compiled:
        run = native_run(loop, prep, cache)
        say("running")
        return run_native(run, reference, pvec, say)
    fn = loop.chunk_function(K, cache)
    say("running")
    log = _Log(loop, settings.log_every)
    s, k, failure, k_bad = s0, 0, None, None
    last_say = time.perf_counter()
    with stop_on_sigint() as stop:
        while k < N and not stop.requested:
            k, s, failure, k_bad, last_say = _interpreted_chunk(
                loop, fn, log, s, k, K, pvec, theta, say, last_say
            )
            if k_bad is not None:
                break
    if k < N and k_bad is None:  # Ctrl-C between chunks: keep what ran
        metrics, count = log.acc.metrics(), log.acc.count
        part = _finish(prep.shape, prep.meta, log.Y, metrics, count, None, None)
        _interrupted(part, k, N, settings.h)
    if k_bad is None and not _finite_within(loop.plant_state(s), settings.divergence_limit):
        k_bad = N  # the state after the last sample is bad: the last interval failed
    metrics, count = log.acc.metrics(), log.acc.count
    return _finish(prep.shape, prep.meta, log.Y, metrics, count, k_bad, failure)


def _interpreted_chunk(loop, fn, log, s, k, K, pvec, theta, say, last_say):  # type: ignore[no-untyped-def]
    """One chunk of the interpreted run from sample k: (k, s, failure, k_bad, last_say)."""
    settings, N = loop.settings, loop.settings.samples
    failure = None
    m = min(K, N - k)
    U = loop.inputs(slice(k, k + m))
    if m < K:  # pad with the last column; the padded samples are dropped
        U = np.hstack([U, np.repeat(U[:, -1:], K - m, axis=1)])
    try:
        S, Y = (np.asarray(a)[:, :m] for a in fn(s, U, pvec, theta))
    except RuntimeError:  # a variable-step solver gave up: locate the sample
        S, Y, failure = _one_by_one(loop, s, U[:, :m], pvec, theta, k)
    bad = _first_bad(loop, Y, settings.divergence_limit)
    if bad is not None:
        log.add(k, Y[:, :bad])
        return k + bad, s, failure, k + bad, last_say
    log.add(k, Y)
    k += Y.shape[1]
    if failure is not None:  # the solver failed over the sample after the last one kept
        return k, s, failure, k, last_say
    s = S[:, -1]
    if time.perf_counter() - last_say > 1.0:  # at most one line a second
        say(f"t = {k * settings.h:g} s of {N * settings.h:g} s")
        last_say = time.perf_counter()
    return k, s, None, None, last_say


class _Stop:
    """Whether Ctrl-C asked the run to stop at the next chunk boundary."""

    requested = False


@contextlib.contextmanager
def stop_on_sigint() -> Iterator[_Stop]:
    """While the block runs, a first SIGINT only asks the run to stop between chunks (a
    second one interrupts at once). In the main thread, and only where SIGINT has
    Python's default handler; elsewhere the block runs as it would without this."""
    stop = _Stop()
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield stop
        return

    def handler(signum: int, frame: Any) -> None:
        if stop.requested:
            raise KeyboardInterrupt
        stop.requested = True

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, old)


def _interrupted(result: SimulationResult, k: int, N: int, h: float) -> None:
    """Raise :class:`~symtdc.errors.RunInterrupted` with the partial ``result``."""
    t = k * h
    result.settings["interrupted_at"] = t
    raise RunInterrupted(f"interrupted at t = {t:g} s of {N * h:g} s ({k} samples run)", t, result)


@dataclass(frozen=True)
class _Prepared:
    """What a run computes from its inputs before the first sample."""

    s0: np.ndarray
    theta: np.ndarray
    p: np.ndarray
    meta: dict[str, Any]
    shape: RunShape


#: (controller, model, params, settings, reference) -> (the objects, their _Prepared)
_PREPARED: dict[tuple[Any, ...], tuple[tuple[Any, ...], _Prepared]] = {}


def _prepared(loop: ClosedLoop, params: ArmParams, z0: np.ndarray | None) -> _Prepared:
    """Initial state, packed parameters and gains, and the result's settings record;
    remembered for a run of the same controller, model, parameters, settings and
    reference again (the 16 most recent), unless ``z0`` is given."""
    held = (loop.controller, loop.model, params, loop.settings, loop.reference)
    try:  # by value (a new ArmParams equal to the last); a URDF model's by identity
        hash(params)
        pkey: Any = params
    except TypeError:
        pkey = ("id", id(params))
    key = (id(held[0]), id(held[1]), pkey, loop.settings, id(held[4]))
    hit = _PREPARED.get(key) if z0 is None else None
    if hit is not None:
        return hit[1]
    ctrl = loop.controller
    meta: dict[str, Any] = {
        "controller": ctrl.describe(),
        "model": {
            "name": loop.model.name,
            "n": loop.model.n,
            "friction": loop.model.friction,
            "friction_velocity": loop.model.friction_velocity,
        },
        "params": params.as_dict(),
        "reference": loop.reference.text,
        "simulation": loop.settings.as_dict(),
    }
    prep = _Prepared(loop.initial_state(params, z0), params.pack(), ctrl.p, meta, RunShape.of(loop))
    for arr in (prep.s0, prep.theta, prep.p):
        arr.flags.writeable = False
    if z0 is None:
        if len(_PREPARED) >= 16:
            del _PREPARED[next(iter(_PREPARED))]
        _PREPARED[key] = (held, prep)
    return prep


def compiled_loop(loop: ClosedLoop, cache: str | None = None) -> tuple[NativeLoop, Any]:
    """The loop's observed step compiled in its C driver and its cache entry
    (:class:`~symtdc.simulation.compiled.CompiledFunction`), loaded once per step and cache
    folder in a process (the cache key is computed on the first call only)."""
    key = (id(loop.step), None if cache is None else str(cache))
    hit = _NATIVE.get(key)
    if hit is None:
        from symtdc.simulation.native import compile_loop
        from symtdc.simulation.observed import observed_step

        if len(_NATIVE) >= 16:
            del _NATIVE[next(iter(_NATIVE))]
        hit = _NATIVE[key] = (loop.step, *compile_loop(observed_step(loop), cache))
    return hit[1], hit[2]


def native_loop(loop: ClosedLoop, cache: str | None = None) -> NativeLoop:
    """The loop's observed step compiled in its C driver (:func:`compiled_loop`)."""
    return compiled_loop(loop, cache)[0]


#: fewest samples per call of the compiled loop (its inputs: (5 n + 2) x 8 bytes each)
NATIVE_CHUNK = 16384

#: (id of the step, cache folder) -> (step, its native loop, its cache entry); the step
#: is held
_NATIVE: dict[tuple[int, str | None], tuple[Any, NativeLoop, Any]] = {}


@dataclass(frozen=True)
class RunShape:
    """What turns a run's raw output into its result: the layouts and the names.

    Built from a :class:`ClosedLoop` (:meth:`of`) or read back from a run plan
    (:mod:`symtdc.simulation.plan`); it holds no CasADi object.
    """

    n: int
    controller: str
    model: str
    trace: Layout
    state: Layout
    z: Layout
    settings: SimSettings

    @classmethod
    def of(cls, loop: ClosedLoop) -> RunShape:
        """The shape of ``loop``'s runs."""
        ctrl = loop.controller
        return cls(
            ctrl.n, ctrl.name, loop.model.name, loop.trace, loop.state, ctrl.z_layout,
            loop.settings,
        )  # fmt: skip

    def plant_state(self, s: np.ndarray) -> np.ndarray:
        """x = (q, dq) of a state s."""
        return plant_state(self.state, s)


@dataclass(frozen=True)
class NativeRun:
    """A compiled run before its first sample: the C loop, the initial state, the packed
    gains and parameters, the result's shape and settings record, and the library's
    cache key (what :mod:`symtdc.simulation.plan` saves)."""

    native: NativeLoop
    s0: np.ndarray
    p: np.ndarray
    theta: np.ndarray
    shape: RunShape
    meta: dict[str, Any]
    library_key: str


def native_run(loop: ClosedLoop, prep: _Prepared, cache: str | None = None) -> NativeRun:
    """The compiled run of ``loop`` from ``prep`` (compiling the loop on a cold cache)."""
    native, compiled = compiled_loop(loop, cache)
    return NativeRun(native, prep.s0, prep.p, prep.theta, prep.shape, prep.meta, compiled.key)


def prepare_native(
    controller: Controller,
    model: RobotModel,
    params: ArmParams,
    settings: SimSettings,
    reference: Reference,
    cache: str | None = None,
) -> NativeRun:
    """:func:`simulate`'s compiled run up to its first sample, with its checks."""
    loop = _checked_loop(controller, model, params, settings, reference)
    return native_run(loop, _prepared(loop, params, None), cache)


def _checked_loop(
    controller: Controller,
    model: RobotModel,
    params: ArmParams,
    settings: SimSettings,
    reference: Reference,
) -> ClosedLoop:
    """The closed loop of a run, after the checks that come before building it: the
    parameters' joint count, and the memory of the samples the run keeps."""
    if params.n != controller.n:
        raise DimensionError(
            f"params: controller has {controller.n} joints, params have {params.n}"
        )
    check_kept(settings.samples, settings.log_every, controller.n, settings.h)
    return build_closed_loop(controller, model, reference, settings)


def run_native(
    run: NativeRun,
    reference: Reference,
    pvec: np.ndarray | None = None,
    say: Callable[[str], None] | None = None,
) -> SimulationResult:
    """The compiled run: per chunk one call of the C loop, which accumulates the metrics,
    tests divergence and keeps every m-th trace column itself. ``pvec`` replaces the
    run's gain vector."""
    say = say or (lambda _msg: None)
    native, shape = run.native, run.shape
    settings, n = shape.settings, shape.n
    N, every = settings.samples, settings.log_every
    # chunks hold only the inputs (the C loop keeps the trace), so they may be long
    K = min(max(settings.chunk, NATIVE_CHUNK), N)
    s = np.array(run.s0, dtype=float)
    acc = initial(n)
    p = np.ascontiguousarray(run.p if pvec is None else pvec, dtype=float)
    th = np.ascontiguousarray(run.theta, dtype=float)
    limit = np.array([settings.divergence_limit])
    Y = np.empty((native.ny, -(-N // every)))  # each signal's samples contiguous
    k, col, k_bad = 0, 0, None
    last_say = time.perf_counter()
    with stop_on_sigint() as stop:
        while k < N and not stop.requested:
            m = min(K, N - k)
            U = _native_inputs(settings, n, reference, k, m)
            first = (-k) % every
            done = native.run(s, U, p, th, limit, acc, Y[:, col:], first, every)
            col += max(0, -(-(done - first) // every))
            k += done
            if done < m:
                k_bad = k
                break
            if time.perf_counter() - last_say > 1.0:  # at most one line a second
                say(f"t = {k * settings.h:g} s of {N * settings.h:g} s")
                last_say = time.perf_counter()
    if k < N and k_bad is None:  # Ctrl-C between chunks: keep what ran
        count = round(float(acc[metric_layout(n).slice("count")][0]))
        part = _finish(shape, run.meta, Y[:, :col], finalise(acc, n), count, None, None)
        _interrupted(part, k, N, settings.h)
    if k_bad is None and not _finite_within(shape.plant_state(s), settings.divergence_limit):
        k_bad = N  # the state after the last sample is bad: the last interval failed
    metrics = finalise(acc, n)
    count = round(float(acc[metric_layout(n).slice("count")][0]))
    return _finish(shape, run.meta, Y[:, :col], metrics, count, k_bad, None)


#: noise-free inputs of runs up to this many samples are kept for the next run
_MEMO_SAMPLES = 200_000
#: (reference, h, k, m, encoder counts) -> (reference, read-only inputs), most recent last
_INPUTS: dict[tuple[int, float, int, int, int], tuple[Reference, np.ndarray]] = {}


def _native_inputs(
    settings: SimSettings, n: int, reference: Reference, k: int, m: int
) -> np.ndarray:
    """Inputs of samples k .. k+m-1, Fortran-ordered. Without noise they depend only on
    the reference, h and the encoder, so a run of the same structure again samples the
    reference once, not once per run."""
    st = settings
    if st.noise_std > 0 or st.samples > _MEMO_SAMPLES:
        return np.asfortranarray(sample_inputs(st, n, reference, slice(k, k + m)))
    key = (id(reference), st.h, k, m, st.encoder_counts)
    hit = _INPUTS.pop(key, None)
    if hit is None:
        U = np.asfortranarray(sample_inputs(st, n, reference, slice(k, k + m)))
        U.flags.writeable = False
        hit = (reference, U)
        if len(_INPUTS) >= 8:
            del _INPUTS[next(iter(_INPUTS))]
    _INPUTS[key] = hit
    return hit[1]


def _first_bad(loop: ClosedLoop, Y: np.ndarray, lim: float) -> int | None:
    """Index of the first sample whose state is non-finite or beyond ``lim``, or whose
    torque is non-finite."""
    if Y.shape[1] == 0:
        return None
    tr = loop.trace
    x = np.vstack([Y[tr.slice("q")], Y[tr.slice("dq")]])
    bad = ~np.isfinite(x).all(axis=0) | (np.abs(x) > lim).any(axis=0)
    bad |= ~np.isfinite(Y[tr.slice("tau")]).all(axis=0)
    return int(np.argmax(bad)) if bad.any() else None


def _finite_within(x: np.ndarray, lim: float) -> bool:
    return bool(np.isfinite(x).all() and (np.abs(x) <= lim).all())


class _Log:
    """Keeps every ``every``-th trace column, and metrics over all samples."""

    def __init__(self, loop: ClosedLoop, every: int) -> None:
        self.loop, self.every = loop, every
        self.cols: list[np.ndarray] = []
        self.acc = MetricAccumulator(loop.controller.n)

    def add(self, k0: int, Y: np.ndarray) -> None:
        if Y.shape[1] == 0:
            return
        tr = self.loop.trace
        self.acc.add(Y[tr.slice("qd")].T - Y[tr.slice("q")].T, Y[tr.slice("tau")].T)
        first = (-k0) % self.every
        # a copy: a strided view would keep the whole chunk alive
        self.cols.append(Y[:, first :: self.every].copy() if self.every > 1 else Y)

    @property
    def Y(self) -> np.ndarray:
        if not self.cols:
            return np.zeros((self.loop.trace.size, 0))
        return np.hstack(self.cols)


def _one_by_one(
    loop: ClosedLoop, s: np.ndarray, U: np.ndarray, p: np.ndarray, theta: np.ndarray, k0: int
) -> tuple[np.ndarray, np.ndarray, str | None]:
    S_cols = [np.zeros((s.size, 0))]
    Y_cols = [np.zeros((loop.trace.size, 0))]
    for j in range(U.shape[1]):
        try:
            sn, y = (np.asarray(a) for a in loop.step(s, U[:, j], p, theta))
        except RuntimeError as exc:
            lines = str(exc).strip().splitlines()
            t = (k0 + j) * loop.settings.h
            why = (
                f"integrator {loop.settings.integrator.name!r} failed over the sample at "
                f"t = {t:g} s ({lines[-1] if lines else 'no message'})"
            )
            return np.hstack(S_cols), np.hstack(Y_cols), why
        S_cols.append(sn)
        Y_cols.append(y)
        s = sn.ravel()
    return np.hstack(S_cols), np.hstack(Y_cols), None  # the chunk failed, its samples did not


def _finish(
    shape: RunShape,
    meta: dict[str, Any],
    Y: np.ndarray,
    metrics: dict[str, list[float]],
    count: int,
    k_bad: int | None,
    failure: str | None,
) -> SimulationResult:
    settings = shape.settings
    tr = shape.trace.unpack(Y)
    every = settings.log_every
    t = np.arange(Y.shape[1]) * settings.h * every
    lim = settings.divergence_limit
    signals = {k: tr[k] for k in ("q", "dq", "tau", "qd", "q_meas")}
    signals["e"] = signals["qd"] - signals["q"]
    z_tr = shape.z.unpack(tr["z"].T) if shape.z.size else {}
    meta = plain(meta)  # the caller's own: the memoised record stays as it is
    t_bad = None if k_bad is None else float(k_bad * settings.h)
    result = SimulationResult(
        t=t,
        signals=signals,
        z=z_tr,
        z_entries=shape.z.entry_names(),
        metrics=metrics,
        settings=meta,
        diverged_at=t_bad,
    )
    if k_bad is not None:
        limit = f"state non-finite or beyond divergence_limit={lim:g} (|q| rad, |dq| rad/s)"
        why = failure if failure else limit
        raise DivergenceError(
            f"{shape.controller} on model '{shape.model}' diverged at t = {t_bad:.6g} s: {why}; "
            f"the partial trajectory ({count} samples) is kept in the error's .result",
            t_bad,  # type: ignore[arg-type]
            result,
        )
    return result
