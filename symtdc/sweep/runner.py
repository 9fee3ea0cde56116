"""Run a batch of cases of one experiment: one chunk Function, mapped over the cases.

:func:`run_batch` is a pure function of (experiment, cases): the local runner, the
process pool and Dask workers all call it, so a case gives the same row wherever it
runs. Within a batch the cases are the columns of one ``Function.map`` call per chunk
(serial, or CasADi's thread pool), each with its own parameters, gains, initial state,
reference and noise.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from symtdc.errors import SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.layout import Field, Layout
from symtdc.reference import check_range
from symtdc.simulation.loop import ClosedLoop, build_closed_loop
from symtdc.simulation.metrics import (
    MetricAccumulator,
    accumulate,
    finalise,
    initial,
    metric_layout,
)
from symtdc.simulation.observed import sample_is_good
from symtdc.simulation.run import _first_bad
from symtdc.sweep.apply import CaseInputs, apply_case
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


_LOOPS: dict[str, tuple[ClosedLoop, Any]] = {}


def _loop(base_key: str, base: Experiment) -> tuple[ClosedLoop, Any]:
    """The closed loop of ``base``, built once per process."""
    if base_key not in _LOOPS:
        if len(_LOOPS) > 8:
            _LOOPS.clear()
        ctrl, model, res = base.build()
        _LOOPS[base_key] = (build_closed_loop(ctrl, model, res.reference, res.settings), res)
    return _LOOPS[base_key]


def experiment_key(base: Experiment) -> str:
    """A stable text key of an experiment (its fields)."""
    return repr(sorted((k, repr(v)) for k, v in vars(base).items()))


def prepare(base: Experiment, cases: Sequence[Case]) -> list[tuple[Case, CaseInputs | str]]:
    """Apply every case to the base experiment: inputs, or the reason it is invalid."""
    loop, res = _loop(experiment_key(base), base)
    n = loop.controller.n
    out: list[tuple[Case, CaseInputs | str]] = []
    applied: list[tuple[int, CaseInputs]] = []
    for case in cases:
        try:
            ci = apply_case(
                case, res.params, res.gains, n, res.settings.q0, res.settings.dq0, res.reference
            )
            if ci.reference is not None:  # as a single run of it would refuse it
                st = res.settings
                try:
                    check_range(ci.reference, st.h, st.samples, st.divergence_limit)
                except SymtdcInputError as exc:
                    raise type(exc)(f"case {case.id}: {exc}") from None
            applied.append((len(out), ci))
            out.append((case, ci))
        except SymtdcInputError as exc:
            out.append((case, str(exc)))
    # every initial state in one call of M and of the forward dynamics
    states = loop.initial_states([(ci.params, ci.q0, ci.dq0, ci.reference) for _, ci in applied])
    for (j, ci), s0 in zip(applied, states, strict=True):
        case = out[j][0]
        out[j] = (case, str(s0) if isinstance(s0, Exception) else dataclasses.replace(ci, s0=s0))
    return out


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
        The experiment every case changes; its settings (compiled or not, chunk) apply.
    cases
        The cases.
    cache
        Directory of compiled code when ``base.settings.compiled``.
    threads
        Threads running the cases at once: with ``compiled``, each case is one call of
        the C loop (:func:`symtdc.simulation.run.native_loop`), which releases the GIL;
        otherwise CasADi's thread pool for the mapped call. 1: serial.
    traces
        Keep every case's trajectory (``q, dq, tau, qd, e``) in ``Row.trace``.
    """
    if base.plant.mujoco:
        from symtdc.sweep.mujoco_batch import run_mujoco_batch

        return run_mujoco_batch(base, cases, cache=cache, traces=traces)
    loop, res = _loop(experiment_key(base), base)
    settings = res.settings
    n = loop.controller.n
    prepared = prepare(base, cases)
    rows: dict[int, Row] = {}
    valid: list[tuple[Case, CaseInputs]] = []
    for case, ci in prepared:
        if isinstance(ci, str):
            rows[case.id] = Row(
                case.id, f"invalid: {ci}", None, _nan_metrics(n), dict(case.changes)
            )
        else:
            valid.append((case, ci))
    if valid:
        if traces or settings.integrator.name != "rk":
            done = _run(loop, settings, valid, cache, threads, traces)
        elif settings.compiled:
            done = _run_native(loop, settings, valid, cache, threads)
        else:
            try:
                done = _run_metrics(loop, settings, valid, cache, threads)
            except RuntimeError:
                done = [_alone(loop, settings, c, ci, cache, traces) for c, ci in valid]
        for row in done:
            rows[row.case] = row
    return [rows[c.id] for c in cases]


_POOLS: dict[int, ThreadPoolExecutor] = {}


def _pool(threads: int) -> ThreadPoolExecutor:
    """A thread pool of ``threads`` workers, made once per size in a process."""
    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="symtdc-case")
    return _POOLS[threads]


def _run_native(
    loop: ClosedLoop,
    settings: Any,
    valid: list[tuple[Case, CaseInputs]],
    cache: str | None,
    threads: int,
) -> list[Row]:
    """Compiled metrics-only batch: each case runs in the C loop of single runs, which
    accumulates its metrics and stops at its first bad sample; no trajectory is kept.
    Cases with the same noise-free inputs share one input array per chunk."""
    from symtdc.simulation.run import NATIVE_CHUNK, native_loop

    native = native_loop(loop, cache)
    n, N = loop.controller.n, settings.samples
    K = min(max(settings.chunk, NATIVE_CHUNK), N)
    limit = np.array([settings.divergence_limit])
    shared: dict[tuple[Any, ...], np.ndarray] = {}
    lock = threading.Lock()

    def inputs(ci: CaseInputs, k: int, m: int) -> np.ndarray:
        std = settings.noise_std if ci.noise_std is None else ci.noise_std
        if std > 0:  # noise of its own: made for this case only
            return np.asfortranarray(_inputs(loop, ci, k, m, m))
        key = (id(ci.reference or loop.reference), ci.encoder_counts, k, m)
        with lock:
            if key not in shared:
                if len(shared) >= 8:  # bounded: long horizons have many chunks
                    del shared[next(iter(shared))]
                shared[key] = np.asfortranarray(_inputs(loop, ci, k, m, m))
            return shared[key]

    packed: dict[int, tuple[Any, np.ndarray]] = {}  # gains shared by cases: packed once

    def gains_vector(gains: Any) -> np.ndarray:
        hit = packed.get(id(gains))
        if hit is None:
            hit = packed[id(gains)] = (gains, np.ascontiguousarray(gains.pack(), dtype=float))
        return hit[1]

    for _, ci in valid:
        gains_vector(ci.gains)

    def one(case: Case, ci: CaseInputs) -> Row:
        s = np.array(ci.s0, dtype=float)
        acc = initial(n)
        p = gains_vector(ci.gains)
        th = np.ascontiguousarray(ci.params.pack(), dtype=float)
        k, k_bad = 0, None
        while k < N:
            m = min(K, N - k)
            done = native.run(s, inputs(ci, k, m), p, th, limit, acc)
            k += done
            if done < m:
                k_bad = k
                break
        if k_bad is None and not np.all(np.isfinite(loop.plant_state(s))):
            k_bad = N  # the state after the last sample is bad: the last interval failed
        t_bad = None if k_bad is None else k_bad * settings.h
        status = "ok" if t_bad is None else "diverged"
        return Row(case.id, status, t_bad, finalise(acc, n), dict(case.changes))

    if threads > 1 and len(valid) > 1:
        return list(_pool(threads).map(lambda cv: one(*cv), valid))
    return [one(case, ci) for case, ci in valid]


def _nan_metrics(n: int) -> dict[str, list[float]]:
    return finalise(initial(n), n)


def fold_layout(loop: ClosedLoop) -> Layout:
    """Layout of the state of :func:`metrics_step`: the closed-loop state s, the metrics'
    running state (:func:`symtdc.simulation.metrics.metric_layout`), whether the case is
    still alive, and the index of its first bad sample (-1 while alive)."""
    return Layout(
        (
            Field("s", loop.state.size, description="closed-loop state"),
            Field("metrics", metric_layout(loop.controller.n).size, description="running state"),
            Field("alive", 1, description="1 until the first bad sample, then 0"),
            Field("k_bad", 1, description="index of the first bad sample, -1 while alive"),
        )
    )


def fold_initial(loop: ClosedLoop, S0: np.ndarray) -> np.ndarray:
    """Initial fold states, a column per case, from the initial closed-loop states S0."""
    lay = fold_layout(loop)
    out = np.zeros((lay.size, S0.shape[1]))
    out[lay.slice("s")] = S0
    out[lay.slice("metrics")] = initial(loop.controller.n)[:, None]
    out[lay.slice("alive")] = 1.0
    out[lay.slice("k_bad")] = -1.0
    return out


def metrics_step(loop: ClosedLoop, limit: float) -> ca.Function:
    """The closed-loop step with the metrics accumulated in its state, and no trace.

    State :func:`fold_layout`: while ``alive``, each sample updates the metrics' running
    state (:func:`symtdc.simulation.metrics.accumulate`); the first sample whose state
    is non-finite or beyond ``limit``, or whose torque is not finite, clears ``alive``
    and records its index. ``fold`` of it returns only the final state, so a sweep moves
    n-sized metrics, not trajectories, out of CasADi.
    """
    st = loop.step
    lay = fold_layout(loop)
    sa = ca.SX.sym("sa", lay.size)
    u = ca.SX.sym("u", st.sparsity_in(1).numel())
    p = ca.SX.sym("p", st.sparsity_in(2).numel())
    th = ca.SX.sym("theta", st.sparsity_in(3).numel())
    acc, alive, k_bad = (sa[lay.slice(k)] for k in ("metrics", "alive", "k_bad"))
    s_next, trace = st(sa[lay.slice("s")], u, p, th)
    tr = loop.trace
    good = sample_is_good(loop, trace, limit)
    ok = ca.logic_and(alive > 0.5, good)
    acc_next = accumulate(acc, trace[tr.slice("qd")] - trace[tr.slice("q")], trace[tr.slice("tau")])
    became_bad = ca.logic_and(alive > 0.5, ca.logic_not(good))
    sa_next = ca.vertcat(
        s_next,
        ca.if_else(ok, acc_next, acc),
        ca.if_else(ok, 1, 0),
        ca.if_else(became_bad, u[0] / loop.settings.h, k_bad),
    )
    return ca.Function(
        "metrics_step", [sa, u, p, th], [sa_next], ["sa", "u", "p", "theta"], ["sa_next"]
    )


def _fold_result(loop: ClosedLoop, sa: np.ndarray) -> tuple[dict[str, list[float]], int | None]:
    """Metrics and first bad sample (None if none) of one final fold state."""
    parts = fold_layout(loop).unpack(sa)
    alive, k_bad = parts["alive"][0], parts["k_bad"][0]
    metrics = finalise(parts["metrics"], loop.controller.n)
    return metrics, (None if alive > 0.5 else round(float(k_bad)))


_CHUNKS: dict[tuple[str, str, int, str | None], ca.Function] = {}


def per_case(iterated: ca.Function, K: int, name: str) -> ca.Function:
    """``(s, U, p, theta)`` with p and theta one column each, over K samples.

    ``mapaccum`` and ``fold`` map every input that is not accumulated, so their p and
    theta are (size x K); this wrapper repeats one column K times, so that a ``map`` over
    cases takes one column of p and theta per case.
    """
    s = ca.MX.sym("s", iterated.sparsity_in(0))
    u = ca.MX.sym("u", iterated.sparsity_in(1))
    p = ca.MX.sym("p", iterated.sparsity_in(2).size1())
    th = ca.MX.sym("theta", iterated.sparsity_in(3).size1())
    outs = iterated(s, u, ca.repmat(p, 1, K), ca.repmat(th, 1, K))
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function(name, [s, u, p, th], outs)


def _native(fn: ca.Function, settings: Any, cache: str | None) -> ca.Function:
    """Compiled and cached, JIT-compiled, or as it is, as the settings ask."""
    if settings.compiled:
        from symtdc.simulation.compiled import compile_function

        return compile_function(fn, cache).function
    if settings.jit:
        from symtdc.simulation.loop import JIT_OPTIONS

        ins = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
        return ca.Function(f"{fn.name()}_jit", ins, fn.call(ins), JIT_OPTIONS)
    return fn


def _case_chunk(
    loop: ClosedLoop, settings: Any, K: int, cache: str | None, kind: str
) -> ca.Function:
    """The per-case chunk: ``metrics`` (a fold of :func:`metrics_step`) or ``trace``."""
    key = (loop.step.serialize(), kind, K, cache)
    if key not in _CHUNKS:
        if kind == "metrics":
            it = metrics_step(loop, settings.divergence_limit).fold(K)
        else:
            it = loop.step.mapaccum("chunk", K)
        if len(_CHUNKS) > 8:
            _CHUNKS.clear()
        _CHUNKS[key] = _native(per_case(it, K, f"case_{kind}_{K}"), settings, cache)
    return _CHUNKS[key]


def _metrics_chunk(loop: ClosedLoop, settings: Any, K: int, cache: str | None) -> ca.Function:
    return _case_chunk(loop, settings, K, cache, "metrics")


def _run_metrics(
    loop: ClosedLoop,
    settings: Any,
    valid: list[tuple[Case, CaseInputs]],
    cache: str | None,
    threads: int,
) -> list[Row]:
    """Metrics-only batch: a fold per chunk, mapped over the cases."""
    N = settings.samples
    K = min(settings.chunk, N)
    B = len(valid)
    F = _mapped(_metrics_chunk(loop, settings, K, cache), B, threads)
    S0, P, TH = _stacked(valid)
    lay = fold_layout(loop)
    SA = fold_initial(loop, S0)
    k = 0
    while k < N:
        m = min(K, N - k)
        if m < K:  # the last, shorter chunk
            F = _mapped(_metrics_chunk(loop, settings, m, cache), B, threads)
        memo: dict[tuple[int, int, int], np.ndarray] = {}
        U = np.hstack([_inputs(loop, ci, k, m, m, memo) for _, ci in valid])
        SA = np.asarray(F(SA, U, P, TH))
        k += m
        if not np.any(SA[lay.slice("alive")] > 0.5):
            break  # every case diverged
    rows = []
    for j, (case, _) in enumerate(valid):
        metrics, k_bad = _fold_result(loop, SA[:, j])
        x_end = loop.plant_state(SA[lay.slice("s"), j])
        if k_bad is None and not np.all(np.isfinite(x_end)) and k >= N:
            k_bad = N
        t_bad = None if k_bad is None else k_bad * settings.h
        status = "ok" if t_bad is None else "diverged"
        rows.append(Row(case.id, status, t_bad, metrics, dict(case.changes)))
    return rows


def _run(
    loop: ClosedLoop,
    settings: Any,
    valid: list[tuple[Case, CaseInputs]],
    cache: str | None,
    threads: int,
    traces: bool,
) -> list[Row]:
    n = loop.controller.n
    N = settings.samples
    K = min(settings.chunk, N)
    B = len(valid)
    F = _mapped(_case_chunk(loop, settings, K, cache, "trace"), B, threads)
    S, P, TH = _stacked(valid)
    tr = loop.trace
    accs = [MetricAccumulator(n) for _ in valid]
    keep: list[list[np.ndarray]] = [[] for _ in valid]
    done: list[float | None] = [None] * B  # divergence time per case
    alive = np.ones(B, dtype=bool)
    lim = settings.divergence_limit
    k = 0
    while k < N and alive.any():
        m = min(K, N - k)
        memo = {}
        U = np.hstack([_inputs(loop, ci, k, m, K, memo) for _, ci in valid])
        try:
            Sn, Y = (np.asarray(a) for a in F(S, U, P, TH))
        except RuntimeError:  # a variable-step solver failed in some case: run them alone
            return [_alone(loop, settings, case, ci, cache, traces) for case, ci in valid]
        for j in range(B):
            if not alive[j]:
                continue
            Yj = Y[:, j * K : j * K + m]
            bad = _first_bad(loop, Yj, lim)
            part = Yj[:, : (m if bad is None else bad)]
            accs[j].add(part[tr.slice("qd")].T - part[tr.slice("q")].T, part[tr.slice("tau")].T)
            if traces:
                keep[j].append(part)
            if bad is not None:
                alive[j] = False
                done[j] = (k + bad) * settings.h
        S = Sn[:, K - 1 :: K] if m == K else Sn[:, m - 1 :: K]
        k += m
    for j in range(B):  # the state after the last sample
        if alive[j] and not np.all(np.isfinite(loop.plant_state(S[:, j]))):
            done[j] = N * settings.h
    rows = []
    for j, (case, _) in enumerate(valid):
        trace = None
        if traces:
            Yj = np.hstack(keep[j]) if keep[j] else np.zeros((tr.size, 0))
            parts = tr.unpack(Yj)
            trace = {key: parts[key] for key in ("q", "dq", "tau", "qd")}
            trace["e"] = trace["qd"] - trace["q"]
            trace["t"] = np.arange(Yj.shape[1]) * settings.h
        status = "ok" if done[j] is None else "diverged"
        rows.append(Row(case.id, status, done[j], accs[j].metrics(), dict(case.changes), trace))
    return rows


def _mapped(chunk: ca.Function, B: int, threads: int) -> ca.Function:
    """``chunk`` mapped over B cases, on CasADi's thread pool when asked."""
    return chunk.map(B, "thread", threads) if threads > 1 and B > 1 else chunk.map(B)


def _stacked(
    valid: list[tuple[Case, CaseInputs]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Initial states (from :func:`prepare`), gains and parameters, a column per case."""
    S = np.column_stack([ci.s0 for _, ci in valid])
    P = np.column_stack([ci.gains.pack() for _, ci in valid])
    TH = np.column_stack([ci.params.pack() for _, ci in valid])
    return S, P, TH


def _alone(
    loop: ClosedLoop, settings: Any, case: Case, ci: CaseInputs, cache: str | None, traces: bool
) -> Row:
    """One case through :func:`symtdc.simulation.simulate`, which locates solver failures."""
    from symtdc.errors import DivergenceError
    from symtdc.simulation import simulate

    s = dataclasses.replace(
        settings,
        q0=ci.q0 if ci.q0 is not None else settings.q0,
        dq0=ci.dq0 if ci.dq0 is not None else settings.dq0,
        seed=ci.seed if ci.seed is not None else settings.seed,
        noise_std=ci.noise_std if ci.noise_std is not None else settings.noise_std,
        encoder_counts=ci.encoder_counts
        if ci.encoder_counts is not None
        else settings.encoder_counts,
    )
    ref = ci.reference or loop.reference
    try:
        r = simulate(loop.controller, loop.model, ci.params, s, ref, p=ci.gains.pack(), cache=cache)
        status, t_bad = "ok", None
    except DivergenceError as exc:
        r, status, t_bad = exc.result, "diverged", exc.time
    trace = None
    if traces:
        trace = {k: r[k] for k in ("q", "dq", "tau", "qd", "e")}
        trace["t"] = r.t
    return Row(case.id, status, t_bad, r.metrics, dict(case.changes), trace)


def _inputs(
    loop: ClosedLoop,
    ci: CaseInputs,
    k: int,
    m: int,
    K: int,
    memo: dict[tuple[int, int, int], np.ndarray] | None = None,
) -> np.ndarray:
    from symtdc.simulation.loop import reference_samples

    ref = ci.reference or loop.reference
    key = (id(ref), k, m)
    values = None
    if memo is not None:  # cases that share a reference share its samples
        if key not in memo:
            memo[key] = reference_samples(ref, np.arange(k, k + m) * loop.settings.h)
        values = memo[key]
    U = loop.inputs(
        slice(k, k + m),
        reference=ci.reference,
        seed=ci.seed,
        noise_std=ci.noise_std,
        encoder_counts=ci.encoder_counts,
        reference_values=values,
    )
    if m < K:  # pad; the padded samples are dropped
        U = np.hstack([U, np.repeat(U[:, -1:], K - m, axis=1)])
    return U
