"""Run a batch of cases of one experiment: the one batch runner of sweeps and tuning.

:func:`run_batch` is a pure function of (experiment, cases): the local runner, the
process pool, threads and Dask workers all call it, so a case gives the same row
wherever it runs. Each case runs in the loop a single run of the experiment runs
(:class:`~symtdc.simulation.run.CompiledLoop`): the C loop with ``compiled``, else
CasADi's (fixed-step or variable-step, interpreted or JIT), a call per chunk of samples,
on a thread pool when asked (the GIL released). The loop accumulates the metrics as the
samples run and stops a case at its first bad sample; kept traces (``traces=True``) are
an option, not another path.
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.errors import DivergenceError, SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.memo import Memo
from symtdc.reference import check_range
from symtdc.simulation.loop import CasadiLoop, ClosedLoop, StepFailedError, build_closed_loop
from symtdc.simulation.result import finalise, initial
from symtdc.sweep.apply import CaseInputs, apply_case
from symtdc.sweep.fingerprint import step_hash
from symtdc.sweep.spec import Case


@dataclass
class Row:
    """The outcome of one case."""

    case: int
    status: str
    diverged_at: float | None
    metrics: dict[str, list[float]]
    changes: dict[str, Any]
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)

    def flat(self) -> dict[str, Any]:
        """CSV columns: case, status, diverged_at, metrics per joint, the changes."""
        out: dict[str, Any] = {
            "case": self.case,
            "status": self.status,
            "diverged_at": "" if self.diverged_at is None else self.diverged_at,
        }
        for k, vals in self.metrics.items():
            for i, x in enumerate(vals):
                out[f"{k}_{i + 1}"] = x
        for k, v in self.changes.items():
            if isinstance(v, (tuple, list)):
                for i, x in enumerate(v):
                    out[f"{k}_{i + 1}"] = x
            else:
                out[k] = v
        return out


#: the valid cases of a batch, with their inputs
Cases = list[tuple[Case, CaseInputs]]
#: the closed loop of each experiment (by :func:`experiment_key`), built once per process
_LOOPS: Memo[tuple[ClosedLoop, Any]] = Memo("sweep closed loops", 8)


def _loop(base: Experiment) -> tuple[ClosedLoop, Any]:
    """The closed loop of ``base`` and its resolved experiment, built once per process."""

    def build() -> tuple[ClosedLoop, Any]:
        ctrl, model, res = base.build()
        return build_closed_loop(ctrl, model, res.reference, res.settings), res

    return _LOOPS.get(experiment_key(base), build)


def experiment_key(base: Experiment) -> str:
    """A stable text key of an experiment: its fields, and the SHA-256 of every file a
    field names (a gains file, a URDF model), so that a file edited in place between two
    sweeps of a long-lived worker is another key, not the old resolved gains."""
    items = []
    for k, v in sorted(vars(base).items()):
        items.append((k, repr(v)))
        path = Path(v.removeprefix("urdf:")) if isinstance(v, str) and v else None
        if path is not None and path.is_file():
            items.append((k + ":sha256", hashlib.sha256(path.read_bytes()).hexdigest()))
    return repr(items)


def prepare(base: Experiment, cases: Sequence[Case]) -> tuple[Cases, dict[int, Row]]:
    """Apply every case to the base experiment: the valid cases with their inputs
    (initial state included), and the rows of the invalid ones by case id."""
    loop, res = _loop(base)
    st, n = res.settings, loop.controller.n
    applied: Cases = []
    invalid: dict[int, Row] = {}
    for case in cases:
        try:
            ci = apply_case(case, res.params, res.gains, n, st.q0, st.dq0, res.reference)
            if ci.reference is not None:  # as a single run of it would refuse it
                try:
                    check_range(ci.reference, st.h, st.samples, st.divergence_limit)
                except SymtdcInputError as exc:
                    raise type(exc)(f"case {case.id}: {exc}") from None
            applied.append((case, ci))
        except SymtdcInputError as exc:
            invalid[case.id] = invalid_row(case, str(exc), n)
    # every initial state in one call of M and of the forward dynamics
    states = loop.initial_states([(ci.params, ci.q0, ci.dq0, ci.reference) for _, ci in applied])
    valid: Cases = []
    for (case, ci), s0 in zip(applied, states, strict=True):
        if isinstance(s0, Exception):
            invalid[case.id] = invalid_row(case, str(s0), n)
        else:
            valid.append((case, dataclasses.replace(ci, s0=s0)))
    return valid, invalid


def run_batch(
    base: Experiment,
    cases: Sequence[Case],
    *,
    cache: str | None = None,
    threads: int = 1,
    traces: bool = False,
) -> list[Row]:
    """Run ``cases`` of ``base``; invalid cases become rows marked ``invalid: ...``.

    Parameters
    ----------
    base
        The experiment every case changes; its settings (compiled or not, JIT, chunk,
        integrator) apply.
    cases
        The cases.
    cache
        Directory of compiled code when ``base.settings.compiled``.
    threads
        Threads running the cases at once, each case one call per chunk of its loop
        (the C loop, or CasADi's), which releases the GIL. 1: serial.
    traces
        Keep every case's trajectory (``t, q, dq, tau, qd, e``) in ``Row.trace``.
    """
    if base.plant.mujoco:
        from symtdc.sweep.mujoco_batch import run_mujoco_batch

        return run_mujoco_batch(base, cases, cache=cache, traces=traces)
    loop, res = _loop(base)
    valid, rows = prepare(base, cases)
    if valid:
        for row in _run(loop, res.settings, valid, cache, threads, traces):
            rows[row.case] = row
    return [rows[c.id] for c in cases]


def invalid_row(case: Case, why: str, n: int) -> Row:
    """The row of a case that cannot run: NaN metrics, the reason in its status."""
    return Row(case.id, f"invalid: {why}", None, finalise(initial(n), n), dict(case.changes))


def compile_loop(base: Experiment, cache: str | None) -> None:
    """Compile the closed loop of a compiled ``base`` now, so every worker finds it cached."""
    if base.settings.compiled:
        _driver(_loop(base)[0], cache)


#: the CasADi loops of the batches that are not compiled, by (step, samples per call, JIT)
_CASADI_LOOPS: Memo[CasadiLoop] = Memo("sweep CasADi loops", 8)


def _driver(loop: ClosedLoop, cache: str | None) -> tuple[Any, int]:
    """The loop over the samples that each case runs, and its samples per call: the C
    loop of single runs (``compiled``) or their CasADi loop (interpreted or JIT), as a
    single run of the experiment would (:class:`~symtdc.simulation.run.CompiledLoop`)."""
    st = loop.settings
    if st.compiled:
        from symtdc.simulation.run import NATIVE_CHUNK, native_loop

        return native_loop(loop, cache), min(max(st.chunk, NATIVE_CHUNK), st.samples)
    K = min(st.chunk, st.samples)
    return _CASADI_LOOPS.get((step_hash(loop.step), K, st.jit), lambda: CasadiLoop(loop, K)), K


def _run(
    loop: ClosedLoop, settings: Any, valid: Cases, cache: str | None, threads: int, traces: bool
) -> list[Row]:
    """Each case in the loop of single runs (:func:`_driver`), which accumulates its
    metrics, stops at its first bad sample (or where a variable-step solver fails) and,
    with ``traces``, keeps its trajectory. Cases with the same noise-free inputs share
    one input array per chunk."""
    driver, K = _driver(loop, cache)
    n, N = loop.controller.n, settings.samples
    limit = np.array([settings.divergence_limit])
    inputs = _shared_inputs(loop)

    def one(case: Case, ci: CaseInputs) -> Row:
        s = np.array(ci.s0, dtype=float)
        acc = initial(n)
        p = np.ascontiguousarray(ci.gains.pack(), dtype=float)
        th = np.ascontiguousarray(ci.params.pack(), dtype=float)
        Y = np.empty((driver.ny, N)) if traces else None
        k, k_bad = 0, None
        while k < N:
            m = min(K, N - k)
            try:
                done = driver.run(s, inputs(ci, k, m), p, th, limit, acc,
                                  None if Y is None else Y[:, k:])  # fmt: skip
            except StepFailedError as exc:  # the solver failed over sample k + exc.done
                done = exc.done
            k += done
            if done < m:
                k_bad = k
                break
        if k_bad is None and not np.all(np.isfinite(loop.plant_state(s))):
            k_bad = N  # the state after the last sample is bad
        trace = None
        if Y is not None:  # the trace columns of the samples that counted
            parts = loop.trace.unpack(Y[:, :k])
            trace = {key: parts[key] for key in ("q", "dq", "tau", "qd")}
            trace["e"] = trace["qd"] - trace["q"]
            trace["t"] = np.arange(k) * settings.h
        t_bad = None if k_bad is None else k_bad * settings.h
        status = "ok" if t_bad is None else "diverged"
        return Row(case.id, status, t_bad, finalise(acc, n), dict(case.changes), trace)

    if threads > 1 and len(valid) > 1:  # a pool per batch: shut down with its batch
        with ThreadPoolExecutor(threads, "symtdc-case") as pool:
            return list(pool.map(lambda cv: one(*cv), valid))
    return [one(case, ci) for case, ci in valid]


def _shared_inputs(loop: ClosedLoop) -> Callable[[CaseInputs, int, int], np.ndarray]:
    """``inputs(ci, k, m)``: the inputs of samples k .. k+m-1 of a case; the cases of one
    batch with the same noise-free inputs share one array (safe from several threads)."""
    shared: dict[tuple[Any, ...], np.ndarray] = {}
    lock = threading.Lock()

    def inputs(ci: CaseInputs, k: int, m: int) -> np.ndarray:
        def make() -> np.ndarray:
            return np.asfortranarray(loop.inputs(
                slice(k, k + m), reference=ci.reference, seed=ci.seed, noise_std=ci.noise_std,
                encoder_counts=ci.encoder_counts,
            ))  # fmt: skip

        std = loop.settings.noise_std if ci.noise_std is None else ci.noise_std
        if std > 0:  # noise of its own: made for this case only
            return make()
        key = (None if ci.reference is None else ci.reference.text, ci.encoder_counts, k, m)
        with lock:
            if key not in shared:
                if len(shared) >= 8:  # bounded: long horizons have many chunks
                    del shared[next(iter(shared))]
                shared[key] = make()
            return shared[key]

    return inputs


def case_settings(settings: Any, ci: CaseInputs) -> Any:
    """``settings`` with the initial state, noise and encoder a case sets."""
    given = {"q0": ci.q0, "dq0": ci.dq0, "seed": ci.seed, "noise_std": ci.noise_std,
             "encoder_counts": ci.encoder_counts}  # fmt: skip
    return dataclasses.replace(settings, **{k: v for k, v in given.items() if v is not None})


def single_row(case: Case, run: Callable[[], Any], traces: bool) -> Row:
    """The row of a case run as one single run (``run()``: its result, or a
    :class:`~symtdc.errors.DivergenceError` with the partial one)."""
    try:
        r, status, t_bad = run(), "ok", None
    except DivergenceError as exc:
        r, status, t_bad = exc.result, "diverged", exc.time
    trace = None
    if traces:
        trace = {k: r.signals[k] for k in ("q", "dq", "tau", "qd", "e")}
        trace["t"] = r.t
    return Row(case.id, status, t_bad, r.metrics, dict(case.changes), trace)
