"""Run a closed loop: chunks of the horizon, each one call into CasADi or C, then
post-process.

:func:`simulate` is the one way to run a closed loop. Interpreted or JIT-compiled
(``settings.jit``), the horizon is cut into chunks of ``settings.chunk`` samples, each a
``mapaccum`` of the closed-loop step. Compiled (``settings.compiled``), it is a
:class:`CompiledLoop`: the observed step in its C driver (:class:`NativeLoop`),
which keeps the metrics, the divergence test and the trace itself, and where the run
starts. One chunk Function serves the whole run, so build time does not grow with the
horizon; the run stops at the first chunk that diverges; and with ``settings.log_every``
> 1 only every m-th sample is kept while the metrics still see every sample, so memory
stays bounded on long runs.

A compiled run's start can be saved in its library's cache entry as a run record
(:meth:`CompiledLoop.save`), named by the content of the experiment it belongs to
(:func:`run_key`); a new process running that experiment again loads the record and the
library (:meth:`CompiledLoop.load`) and builds nothing in CasADi. The per-sample inputs
are sampled again with numpy (:func:`~symtdc.simulation.loop.sample_inputs`). A record,
like every file of the entry, is used only while its SHA-256 matches the entry's manifest
(:mod:`symtdc.simulation.compiled`); anything else means no record, and the run builds as
usual and saves a new one.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from symtdc._outputs import plain
from symtdc._validate import check_kept
from symtdc.controllers.base import Controller
from symtdc.errors import DimensionError, DivergenceError, RunInterrupted, ToolchainNotFoundError
from symtdc.layout import Field, Layout, input_layout, plant_state
from symtdc.memo import Memo
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation.compiled import (
    CompilerOptions,
    NativeLoop,
    add_extra,
    compile_loop,
    default_cache_dir,
    load_native_loop,
    open_entry,
    read_extra,
)
from symtdc.simulation.loop import (
    CasadiLoop,
    ClosedLoop,
    SimSettings,
    StepFailedError,
    build_closed_loop,
    observed_step,
    sample_inputs,
    value_key,
)
from symtdc.simulation.result import SimulationResult, finalise, initial, metric_layout
from symtdc.toolchain import find_tool

#: the status lines of one run ("building ...", "running", "t = ..."), at DEBUG: a batch
#: runs thousands; ``symtdc simulate`` shows them (it sets this logger's level)
log = logging.getLogger(__name__)


def simulate(
    controller: Controller,
    model: RobotModel,
    params: ArmParams | None = None,
    settings: SimSettings | None = None,
    reference: Reference | None = None,
    p: np.ndarray | None = None,
    z0: np.ndarray | None = None,
    cache: str | None = None,
    *,
    record: str | None = None,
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
    cache
        Directory of compiled code for ``settings.compiled``
        (:mod:`symtdc.simulation.compiled`); the platform's cache by default.
    record
        With ``settings.compiled``: save the run's start in its library's cache entry
        under this name (:meth:`CompiledLoop.save`; :meth:`Experiment.run
        <symtdc.experiment.Experiment.run>` names it by the experiment's content).

    Status lines go to the ``logging`` logger of this module, at DEBUG.

    Raises
    ------
    DivergenceError
        If the state goes non-finite or beyond ``settings.divergence_limit``; its
        ``result`` holds the trajectory up to the first bad sample.
    """
    settings = settings or SimSettings(h=controller.h)
    params = params or ArmParams.default(controller.n)
    reference = reference or Reference.sine(controller.n)
    if params.n != controller.n:
        raise DimensionError(
            f"params: controller has {controller.n} joints, params have {params.n}"
        )
    check_kept(settings.samples, settings.log_every, controller.n, settings.h)
    settings.check_compiler()
    loop = build_closed_loop(controller, model, reference, settings)
    run = CompiledLoop.build(loop, params, cache, z0)
    if record is not None and settings.compiled:
        run.save(record)
    # a raw gain vector is validated like the gains dataclass it stands for
    return run.run(reference, None if p is None else controller.gains.from_p(p).pack())


class _Clock:
    """Logs ``t = ... s of ... s`` at most once a second."""

    def __init__(self, settings: SimSettings) -> None:
        self.h, self.N, self.last = settings.h, settings.samples, time.perf_counter()

    def tick(self, k: int) -> None:
        if time.perf_counter() - self.last > 1.0:
            log.debug(f"t = {k * self.h:g} s of {self.N * self.h:g} s")
            self.last = time.perf_counter()


@contextlib.contextmanager
def stop_on_sigint() -> Iterator[threading.Event]:
    """While the block runs, a first SIGINT only asks the run to stop between chunks (it
    sets the event; a second one interrupts at once). In the main thread, and only where
    SIGINT has Python's default handler; elsewhere the block runs as it would without
    this."""
    stop = threading.Event()
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield stop
        return

    def handler(signum: int, frame: Any) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, old)


@dataclass(frozen=True)
class RunShape:
    """What turns a run's raw output into its result: the layouts and the names.

    Made from a :class:`ClosedLoop` or read back from a run record
    (:meth:`CompiledLoop.load`); it holds no CasADi object.
    """

    n: int
    controller: str
    model: str
    trace: Layout
    state: Layout
    z: Layout
    settings: SimSettings


#: where a run starts: s_0, p, theta, the result's shape and settings record
_Start = tuple[np.ndarray, np.ndarray, np.ndarray, RunShape, dict[str, Any]]
#: the starts of runs: by the values of controller, model, parameters, settings, reference
_PREPARED: Memo[_Start] = Memo("run starts", 16)


def _prepared(loop: ClosedLoop, params: ArmParams, z0: np.ndarray | None) -> _Start:
    """Initial state, packed gains and parameters, the result's shape and settings
    record; remembered for a run of the same values again, unless ``z0`` is given."""
    if z0 is not None:
        return _prepare(loop, params, z0)
    key = (
        *loop.key, repr(loop.controller.gains), repr(params), loop.settings,
        value_key(loop.reference),
    )  # fmt: skip
    return _PREPARED.get(key, lambda: _prepare(loop, params, None))


def run_meta(
    controller: Controller,
    model: RobotModel,
    params: Any,
    reference: Reference,
    settings: SimSettings,
) -> dict[str, Any]:
    """The settings record of a run's result: the controller, the model, the parameters,
    the reference and the settings it was run with."""
    return {
        "controller": controller.describe(),
        "model": {k: getattr(model, k) for k in ("name", "n", "friction", "friction_velocity")},
        "params": params.as_dict(),
        "reference": reference.text,
        "simulation": settings.as_dict(),
    }


def _prepare(loop: ClosedLoop, params: ArmParams, z0: np.ndarray | None) -> _Start:
    ctrl = loop.controller
    meta = run_meta(ctrl, loop.model, params, loop.reference, loop.settings)
    s0, p, theta = loop.initial_state(params, z0), ctrl.p, params.pack()
    for arr in (s0, p, theta):
        arr.flags.writeable = False
    shape = RunShape(
        ctrl.n, ctrl.name, loop.model.name, loop.trace, loop.state, ctrl.z_layout, loop.settings
    )
    return s0, p, theta, shape, meta


#: fewest samples per call of the compiled loop (its inputs: (5 n + 2) x 8 bytes each)
NATIVE_CHUNK = 16384

#: format tag of a compiled loop's run records
RECORD_FORMAT = "symtdc-run/4"

#: compiled libraries by (closed-loop structure, cache folder): the C loop, its cache
#: key and its entry
_LIBRARIES: Memo[tuple[NativeLoop, str, Path]] = Memo("compiled loops", 16)


def native_loop(loop: ClosedLoop, cache: str | None = None) -> NativeLoop:
    """The observed step of ``loop`` in its C driver (:class:`NativeLoop`),
    compiled on a cold cache, loaded once per structure and cache folder in a process:
    what a batch runs case after case."""
    return _library(loop, cache)[0]


def _library(loop: ClosedLoop, cache: str | None) -> tuple[NativeLoop, str, Path]:
    def build() -> tuple[NativeLoop, str, Path]:
        native, compiled = compile_loop(observed_step(loop), cache)
        return native, compiled.key, compiled.path

    return _LIBRARIES.get((loop.key, None if cache is None else str(cache)), build)


@dataclass(frozen=True)
class CompiledLoop:
    """A closed loop ready to run: its loop over the samples, and where its runs start.

    The loop is the observed step (:func:`~symtdc.simulation.loop.observed_step`: the
    step with the metrics and the divergence test) in the C driver, compiled and cached
    (:class:`~symtdc.simulation.compiled.NativeLoop`, ``settings.compiled``; ``key`` and
    ``entry`` name its cache entry, :mod:`symtdc.simulation.compiled`), or in CasADi,
    interpreted or JIT-compiled (:class:`~symtdc.simulation.loop.CasadiLoop`); both
    take the same arguments and keep the same trace, metrics and divergence test. Beside
    it: the initial state s_0, the packed gains p and parameters theta, the result's
    shape and settings record. :meth:`build` makes it from a :class:`ClosedLoop`. A
    compiled one holds no CasADi object: :meth:`save` writes its start into the library's
    cache entry as a run record, and :meth:`load` reads one back in a new process, so
    that a run of a known experiment builds nothing in CasADi.
    """

    driver: NativeLoop | CasadiLoop
    key: str | None
    entry: Path | None
    s0: np.ndarray
    p: np.ndarray
    theta: np.ndarray
    shape: RunShape
    meta: dict[str, Any]

    @classmethod
    def build(
        cls,
        loop: ClosedLoop,
        params: ArmParams,
        cache: str | None = None,
        z0: np.ndarray | None = None,
    ) -> CompiledLoop:
        """The run of ``loop`` on ``params``: with ``settings.compiled`` its C loop
        (compiled on a cold cache), else its CasADi loop (interpreted, or JIT-compiled
        with ``settings.jit``)."""
        settings = loop.settings
        N = settings.samples
        start = _prepared(loop, params, z0)
        if settings.compiled:
            log.debug(f"building the compiled loop for {N} samples")
            return cls(*_library(loop, cache), *start)
        K = min(settings.chunk, N)
        mode = "JIT" if settings.jit else "VM"
        log.debug(f"building a {K}-sample chunk ({mode}) for {N} samples")
        return cls(CasadiLoop(loop, K), None, None, *start)

    def save(self, name: str) -> bool:
        """Save this run's start in the library's cache entry as ``run-<name>.json``
        (listed with its SHA-256 in the entry's manifest); False when it was not saved:
        the settings record does not survive JSON unchanged, or the entry is not writable
        (a record only saves time, so neither is an error)."""
        if self.key is None or self.entry is None:
            raise ValueError("only a compiled loop has a cache entry to save its run in")
        shape = self.shape
        doc = {
            "format": RECORD_FORMAT,
            "name": name,
            "library_key": self.key,
            "s0": self.s0.tolist(),
            "p": self.p.tolist(),
            "theta": self.theta.tolist(),
            "n": shape.n,
            "controller": shape.controller,
            "model": shape.model,
            "layouts": {k: _fields(getattr(shape, k)) for k in ("trace", "state", "z")},
            "meta": self.meta,
        }
        try:
            text = json.dumps(doc)
        except (TypeError, ValueError):
            return False
        if json.loads(text)["meta"] != self.meta:  # e.g. a tuple, which JSON makes a list
            return False
        return add_extra(self.entry, self.key, f"run-{name}.json", text + "\n")

    @classmethod
    def load(cls, cache: str | None, name: str, settings: SimSettings) -> CompiledLoop | None:
        """The compiled run saved as ``name`` (:meth:`save`) in the cache, its library
        loaded, or None when there is none that can be used: the record or the library
        missing, edited (their SHA-256 against the entry's manifest) or built for other
        sizes."""
        root = Path(cache) if cache is not None else default_cache_dir()
        for path in root.glob(f"??/*/run-{name}.json"):
            entry = path.parent
            text = read_extra(entry, entry.name, path.name)
            try:
                doc = json.loads(text) if text is not None else None
                if isinstance(doc, dict) and doc.get("format") == RECORD_FORMAT:
                    found = cls._from_record(doc, name, entry, settings)
                    if found is not None:
                        log.debug(
                            f"compiled loop and initial state from the run plan {name[:12]} "
                            "(no build)"
                        )
                        return found
            except (
                OSError,
                ValueError,
                KeyError,
                TypeError,
                IndexError,
                RuntimeError,
                ctypes.ArgumentError,
            ):
                pass
        return None

    @classmethod
    def _from_record(
        cls, doc: dict[str, Any], name: str, entry: Path, settings: SimSettings
    ) -> CompiledLoop | None:
        key = str(doc["library_key"])
        if doc["name"] != name or key != entry.name or not isinstance(doc["meta"], dict):
            return None
        layouts = {k: _layout(v) for k, v in doc["layouts"].items()}
        shape = RunShape(
            int(doc["n"]), str(doc["controller"]), str(doc["model"]), layouts["trace"],
            layouts["state"], layouts["z"], settings,
        )  # fmt: skip
        s0, p, theta = (np.array(doc[k], dtype=float) for k in ("s0", "p", "theta"))
        n = shape.n
        sizes = [
            s0.size, input_layout(n).size, shape.trace.size, metric_layout(n).size, p.size,
            theta.size,
        ]  # fmt: skip
        native, _ = open_entry(
            entry, key, "", lambda _n, lib: load_native_loop(lib, *sizes), _no_build
        )
        if [getattr(native, k) for k in _SIZES] != sizes:  # loaded before, for other sizes
            return None
        for a in (s0, p, theta):
            a.flags.writeable = False
        return cls(native, key, entry, s0, p, theta, shape, doc["meta"])

    def run(self, reference: Reference, p: np.ndarray | None = None) -> SimulationResult:
        """The run on ``reference``: per chunk one call of the loop, which accumulates
        the metrics, tests divergence and keeps every m-th trace column itself. ``p``
        replaces the run's gain vector."""
        driver, shape = self.driver, self.shape
        settings, n = shape.settings, shape.n
        N, every = settings.samples, settings.log_every
        # the C loop's chunks hold only the inputs (it keeps the trace), so they may be long
        K = driver.samples if isinstance(driver, CasadiLoop) else max(settings.chunk, NATIVE_CHUNK)
        K = min(K, N)
        s = np.array(self.s0, dtype=float)
        acc = initial(n)
        pv = np.ascontiguousarray(self.p if p is None else p, dtype=float)
        th = np.ascontiguousarray(self.theta, dtype=float)
        limit = np.array([settings.divergence_limit])
        Y = np.empty((driver.ny, -(-N // every)))  # each signal's samples contiguous
        k, col, k_bad, failure = 0, 0, None, None
        log.debug("running")
        clock = _Clock(settings)
        with stop_on_sigint() as stop:
            while k < N and not stop.is_set():
                m = min(K, N - k)
                U = _native_inputs(settings, n, reference, k, m)
                first = (-k) % every
                try:
                    done = driver.run(s, U, pv, th, limit, acc, Y[:, col:], first, every)
                except StepFailedError as exc:  # a variable-step solver gave up
                    done, t = exc.done, (k + exc.done) * settings.h
                    failure = (
                        f"integrator {settings.integrator.name!r} failed over the sample at "
                        f"t = {t:g} s ({exc.why})"
                    )
                col += max(0, -(-(done - first) // every))
                k += done
                if done < m:
                    k_bad = k
                    break
                clock.tick(k)
        if k < N and k_bad is None:  # Ctrl-C between chunks: keep what ran
            part, t = _finish(shape, self.meta, Y[:, :col], acc, None, None), k * settings.h
            part.settings["interrupted_at"] = t
            raise RunInterrupted(
                f"interrupted at t = {t:g} s of {N * settings.h:g} s ({k} samples run)", t, part
            )
        x = plant_state(shape.state, s)
        if k_bad is None and not _finite_within(x, settings.divergence_limit):
            k_bad = N  # the state after the last sample is bad: the last interval failed
        return _finish(shape, self.meta, Y[:, :col], acc, k_bad, failure)


#: the sizes of a run record's arrays that its library checks: state, input, trace, metric
#: accumulators, gains, parameters
_SIZES = ("ns", "nu", "ny", "nacc", "np_", "nth")


def _no_build() -> None:
    raise ValueError("no library in the entry")  # a record never compiles: it is not used


def _layout(fields: Any) -> Layout:
    return Layout(tuple(Field(str(f[0]), int(f[1]), int(f[2])) for f in fields))


def _fields(layout: Layout) -> list[list[Any]]:
    return [[f.name, f.rows, f.cols] for f in layout.fields]


@functools.cache
def code_identity() -> str:
    """SHA-256 of the relative path and the contents of every ``.py``, ``.c`` and ``.j2``
    file of the installed ``symtdc`` package that a run is made of (all but the
    ``benchmark``, ``cli``, ``codegen``, ``lmi``, ``realtime``, ``reproduction``, ``sweep``
    and ``tuning`` folders, which a run of an experiment does not import: the same files
    in an editable install, where ``codegen`` and ``lmi`` are folders beside the package,
    and in a wheel's, where they are inside it)."""
    h = hashlib.sha256()
    root = _PACKAGE
    for dirpath, dirnames, filenames in os.walk(root):
        top = dirpath == root
        dirnames[:] = sorted(
            d for d in dirnames if d != "__pycache__" and not (top and d in _NOT_RUN)
        )
        rel = os.path.relpath(dirpath, root).replace(os.sep, "/")
        for name in sorted(filenames):
            if name.endswith((".py", ".c", ".j2")):
                with open(os.path.join(dirpath, name), "rb") as fh:
                    data = fh.read()
                h.update(f"{rel}/{name}:{len(data)}\n".encode())
                h.update(data)
    return h.hexdigest()


_PACKAGE = str(Path(__file__).resolve().parents[1])
_NOT_RUN = frozenset(
    {"benchmark", "cli", "codegen", "lmi", "realtime", "reproduction", "sweep", "tuning"}
)


def run_key(material: Mapping[str, Any]) -> str:
    """The name of the run record of an experiment described by ``material``
    (:meth:`Experiment.plan_material <symtdc.experiment.Experiment.plan_material>`): a
    SHA-256 of it, of the code (:func:`code_identity`), of the CasADi and numpy versions
    and of the C compiler (its path, size and modification time). Other code, another
    CasADi or another compiler gives another name, so a record is never used for code it
    was not made by."""
    options = CompilerOptions()
    try:
        exe = Path(find_tool(options.compiler)).resolve()
        st = exe.stat()
        compiler = f"{exe}:{st.st_size}:{st.st_mtime_ns}"
    except (ToolchainNotFoundError, OSError):
        compiler = f"{options.compiler}: not found"
    doc = {
        "format": RECORD_FORMAT,
        "code": code_identity(),
        "casadi": ca.__version__,
        "numpy": np.__version__,
        "compiler": [options.compiler, list(options.flags), compiler],
        "experiment": material,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


#: noise-free inputs of runs up to this many samples are kept for the next run
_MEMO_SAMPLES = 200_000
#: read-only inputs by (reference, h, k, m, encoder counts)
_INPUTS: Memo[np.ndarray] = Memo("noise-free inputs", 8)


def _native_inputs(
    settings: SimSettings, n: int, reference: Reference, k: int, m: int
) -> np.ndarray:
    """Inputs of samples k .. k+m-1, Fortran-ordered. Without noise they depend only on
    the reference, h and the encoder, so a run of the same structure again samples the
    reference once, not once per run."""
    st = settings

    def sample() -> np.ndarray:
        U = np.asfortranarray(sample_inputs(st, n, reference, slice(k, k + m)))
        U.flags.writeable = False
        return U

    if st.noise_std > 0 or st.samples > _MEMO_SAMPLES:
        return sample()
    return _INPUTS.get((value_key(reference), st.h, k, m, st.encoder_counts), sample)


def first_bad(tr: Layout, Y: np.ndarray, lim: float) -> int | None:
    """Index of the first trace column (layout ``tr``) whose state is non-finite or
    beyond ``lim``, or whose torque is non-finite."""
    if Y.shape[1] == 0:
        return None
    x = np.vstack([Y[tr.slice("q")], Y[tr.slice("dq")]])
    bad = ~np.isfinite(x).all(axis=0) | (np.abs(x) > lim).any(axis=0)
    bad |= ~np.isfinite(Y[tr.slice("tau")]).all(axis=0)
    return int(np.argmax(bad)) if bad.any() else None


def _finite_within(x: np.ndarray, lim: float) -> bool:
    return bool(np.isfinite(x).all() and (np.abs(x) <= lim).all())


def _finish(
    shape: RunShape,
    meta: dict[str, Any],
    Y: np.ndarray,
    acc: np.ndarray,
    k_bad: int | None,
    failure: str | None,
) -> SimulationResult:
    """The result of a run from its kept trace columns ``Y`` and metric state ``acc``;
    raises :class:`~symtdc.errors.DivergenceError` with it when ``k_bad`` is a sample."""
    settings, n = shape.settings, shape.n
    count = round(float(acc[metric_layout(n).slice("count")][0]))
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
        metrics=finalise(acc, n),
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
