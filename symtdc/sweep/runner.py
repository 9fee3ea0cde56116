"""Run a batch of cases of one experiment: the one batch runner of sweeps and tuning.

:func:`run_batch` is a pure function of (experiment, cases): the local runner, the
process pool, threads and Dask workers all call it, so a case gives the same row
wherever it runs. Each case runs one of two ways, as the experiment's settings say:

- compiled: in the C loop of single runs, a call per chunk of samples, on a thread pool
  (the GIL released);
- otherwise: as a column of one ``Function.map`` call per chunk (serial, or CasADi's
  thread pool) of :func:`metrics_step`, fixed-step or variable-step, interpreted or JIT.

Both accumulate the metrics as the samples run and stop a case at its first bad sample;
kept traces (``traces=True``) are an option of both, not another path.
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

import casadi as ca
import numpy as np

from symtdc.errors import DivergenceError, SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.layout import Field, Layout
from symtdc.memo import Memo
from symtdc.reference import check_range
from symtdc.simulation.loop import ClosedLoop, build_closed_loop
from symtdc.simulation.metrics import accumulate, finalise, initial, metric_layout
from symtdc.simulation.observed import sample_is_good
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
        Threads running the cases at once: with ``compiled``, each case is one call of
        the C loop of single runs, which releases the GIL; otherwise CasADi's thread
        pool for the mapped call. 1: serial.
    traces
        Keep every case's trajectory (``t, q, dq, tau, qd, e``) in ``Row.trace``.
    """
    if base.plant.mujoco:
        from symtdc.sweep.mujoco_batch import run_mujoco_batch

        return run_mujoco_batch(base, cases, cache=cache, traces=traces)
    loop, res = _loop(base)
    valid, rows = prepare(base, cases)
    if valid:
        run = _run_compiled if res.settings.compiled else _run_mapped
        for row in run(loop, res.settings, valid, cache, threads, traces):
            rows[row.case] = row
    return [rows[c.id] for c in cases]


def invalid_row(case: Case, why: str, n: int) -> Row:
    """The row of a case that cannot run: NaN metrics, the reason in its status."""
    return Row(case.id, f"invalid: {why}", None, finalise(initial(n), n), dict(case.changes))


def _native(loop: ClosedLoop, cache: str | None) -> tuple[Any, int]:
    """The loop's step compiled in the C loop of single runs, and the fewest samples per
    call of it: the batch's one way into :mod:`symtdc.simulation.run`."""
    from symtdc.simulation.run import NATIVE_CHUNK, native_loop

    return native_loop(loop, cache), NATIVE_CHUNK


def compile_loop(base: Experiment, cache: str | None) -> None:
    """Compile the closed loop of a compiled ``base`` now, so every worker finds it cached."""
    if base.settings.compiled:
        _native(_loop(base)[0], cache)


#: thread pools by size, made once per process
_POOLS: Memo[ThreadPoolExecutor] = Memo("sweep thread pools", 4)


def _in_pool(threads: int, one: Callable[[Case, CaseInputs], Row], valid: Cases) -> list[Row]:
    """``one`` of every case, on ``threads`` threads when there are several."""
    if threads > 1 and len(valid) > 1:
        pool = _POOLS.get(threads, lambda: ThreadPoolExecutor(threads, "symtdc-case"))
        return list(pool.map(lambda cv: one(*cv), valid))
    return [one(case, ci) for case, ci in valid]


def _run_compiled(
    loop: ClosedLoop, settings: Any, valid: Cases, cache: str | None, threads: int, traces: bool
) -> list[Row]:
    """Each case in the C loop of single runs, which accumulates its metrics, stops at
    its first bad sample and, with ``traces``, keeps its trajectory. Cases with the same
    noise-free inputs share one input array per chunk."""
    native, fewest = _native(loop, cache)
    n, N = loop.controller.n, settings.samples
    K = min(max(settings.chunk, fewest), N)
    limit = np.array([settings.divergence_limit])
    shared: dict[tuple[Any, ...], np.ndarray] = {}  # this batch's noise-free inputs
    lock = threading.Lock()

    def inputs(ci: CaseInputs, k: int, m: int) -> np.ndarray:
        std = settings.noise_std if ci.noise_std is None else ci.noise_std
        if std > 0:  # noise of its own: made for this case only
            return np.asfortranarray(_inputs(loop, ci, k, m))
        key = (_reference_key(ci), ci.encoder_counts, k, m)
        with lock:
            if key not in shared:
                if len(shared) >= 8:  # bounded: long horizons have many chunks
                    del shared[next(iter(shared))]
                shared[key] = np.asfortranarray(_inputs(loop, ci, k, m))
            return shared[key]

    def one(case: Case, ci: CaseInputs) -> Row:
        s = np.array(ci.s0, dtype=float)
        acc = initial(n)
        p = np.ascontiguousarray(ci.gains.pack(), dtype=float)
        th = np.ascontiguousarray(ci.params.pack(), dtype=float)
        Y = np.empty((native.ny, N)) if traces else None
        k, k_bad = 0, None
        while k < N:
            m = min(K, N - k)
            U = inputs(ci, k, m)
            done = native.run(s, U, p, th, limit, acc, None if Y is None else Y[:, k:])
            k += done
            if done < m:
                k_bad = k
                break
        return _row(loop, case, k_bad, s, finalise(acc, n), None if Y is None else Y[:, :k])

    return _in_pool(threads, one, valid)


def _reference_key(ci: CaseInputs) -> str | None:
    """The case's own reference by its text (``None``: the experiment's)."""
    return None if ci.reference is None else ci.reference.text


def _row(
    loop: ClosedLoop,
    case: Case,
    k_bad: int | None,
    s: np.ndarray,
    metrics: dict[str, list[float]],
    Y: np.ndarray | None,
) -> Row:
    """The row of a case that ran: diverged at sample ``k_bad`` (None: not before its
    last state ``s``); ``Y``, the trace columns of the samples that counted, when kept."""
    h = loop.settings.h
    if k_bad is None and not np.all(np.isfinite(loop.plant_state(s))):
        k_bad = loop.settings.samples  # the state after the last sample is bad
    trace = None
    if Y is not None:
        parts = loop.trace.unpack(Y)
        trace = {key: parts[key] for key in ("q", "dq", "tau", "qd")}
        trace["e"] = trace["qd"] - trace["q"]
        trace["t"] = np.arange(Y.shape[1]) * h
    t_bad = None if k_bad is None else k_bad * h
    status = "ok" if t_bad is None else "diverged"
    return Row(case.id, status, t_bad, metrics, dict(case.changes), trace)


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


def metrics_step(loop: ClosedLoop, limit: float, trace: bool = False) -> ca.Function:
    """The closed-loop step with the metrics accumulated in its state.

    State :func:`fold_layout`: while ``alive``, each sample updates the metrics' running
    state (:func:`symtdc.simulation.metrics.accumulate`); the first sample whose state
    is non-finite or beyond ``limit``, or whose torque is not finite, clears ``alive``
    and records its index. ``fold`` of it returns only the final state, so a batch moves
    n-sized metrics, not trajectories, out of CasADi; with ``trace`` the sample's trace
    column is a second output. An SX step gives an SX function, any other (a
    variable-step integrator, a split plant) an MX one.
    """
    st = loop.step
    lay = fold_layout(loop)
    sym = ca.SX.sym if st.is_a("SXFunction") else ca.MX.sym
    sa = sym("sa", lay.size)
    u = sym("u", st.sparsity_in(1).numel())
    p = sym("p", st.sparsity_in(2).numel())
    th = sym("theta", st.sparsity_in(3).numel())
    acc, alive, k_bad = (sa[lay.slice(k)] for k in ("metrics", "alive", "k_bad"))
    s_next, y = st(sa[lay.slice("s")], u, p, th)
    tr = loop.trace
    good = sample_is_good(loop, y, limit)
    ok = ca.logic_and(alive > 0.5, good)
    acc_next = accumulate(acc, y[tr.slice("qd")] - y[tr.slice("q")], y[tr.slice("tau")])
    became_bad = ca.logic_and(alive > 0.5, ca.logic_not(good))
    sa_next = ca.vertcat(
        s_next,
        ca.if_else(ok, acc_next, acc),
        ca.if_else(ok, 1, 0),
        ca.if_else(became_bad, u[0] / loop.settings.h, k_bad),
    )
    outs, names = ([sa_next, y], ["sa_next", "trace"]) if trace else ([sa_next], ["sa_next"])
    return ca.Function("metrics_step", [sa, u, p, th], outs, ["sa", "u", "p", "theta"], names)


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


#: per-case chunks by (step, samples, traces, limit, JIT)
_CHUNKS: Memo[ca.Function] = Memo("sweep chunk functions", 8)


def _chunk(loop: ClosedLoop, settings: Any, K: int, traces: bool, step: str) -> ca.Function:
    """K samples of :func:`metrics_step` for one case, JIT-compiled if the settings ask;
    ``step``: the step's hash (:func:`~symtdc.sweep.fingerprint.step_hash`)."""

    def build() -> ca.Function:
        fn = per_case(metrics_step(loop, settings.divergence_limit, traces).fold(K), K, "case")
        if not settings.jit:
            return fn
        from symtdc.simulation.loop import JIT_OPTIONS

        ins = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
        return ca.Function(f"{fn.name()}_jit", ins, fn.call(ins), JIT_OPTIONS)

    return _CHUNKS.get((step, K, traces, settings.divergence_limit, settings.jit), build)


def _run_mapped(
    loop: ClosedLoop, settings: Any, valid: Cases, cache: str | None, threads: int, traces: bool
) -> list[Row]:
    """Every case a column of one mapped call per chunk of samples (:func:`_chunk`);
    a variable-step solver that fails in some case sends every case through
    :func:`_alone`, which locates the failure."""
    n, N = loop.controller.n, settings.samples
    K, B = min(settings.chunk, N), len(valid)
    lay = fold_layout(loop)
    SA = np.zeros((lay.size, B))  # the fold states, a column per case
    SA[lay.slice("s")] = np.column_stack([ci.s0 for _, ci in valid])
    SA[lay.slice("metrics")] = initial(n)[:, None]
    SA[lay.slice("alive")], SA[lay.slice("k_bad")] = 1.0, -1.0
    P = np.column_stack([ci.gains.pack() for _, ci in valid])
    TH = np.column_stack([ci.params.pack() for _, ci in valid])
    step = step_hash(loop.step)
    mapped: dict[int, ca.Function] = {}  # by chunk length: K, and the last one's
    kept: list[np.ndarray] = []
    k = 0
    while k < N:
        m = min(K, N - k)
        if m not in mapped:
            fn = _chunk(loop, settings, m, traces, step)
            mapped[m] = fn.map(B, "thread", threads) if threads > 1 and B > 1 else fn.map(B)
        F = mapped[m]
        refs: dict[Any, np.ndarray] = {}  # cases that share a reference share its samples
        U = np.hstack([_inputs(loop, ci, k, m, refs) for _, ci in valid])
        try:
            out = F(SA, U, P, TH)
        except RuntimeError:  # a variable-step solver failed in some case: run them alone
            return [_alone(loop, settings, case, ci, cache, traces) for case, ci in valid]
        SA = np.asarray(out[0] if traces else out)
        if traces:
            kept.append(np.asarray(out[1]))
        k += m
        if not np.any(SA[lay.slice("alive")] > 0.5):
            break  # every case diverged
    rows = []
    for j, (case, _) in enumerate(valid):
        parts = lay.unpack(SA[:, j])
        k_bad = None if parts["alive"][0] > 0.5 else round(float(parts["k_bad"][0]))
        Y = None
        if traces:  # the columns of case j in each chunk, up to its first bad sample
            Y = np.hstack([c.reshape(c.shape[0], B, -1)[:, j] for c in kept])
            Y = Y[:, : k if k_bad is None else k_bad]
        rows.append(_row(loop, case, k_bad, parts["s"], finalise(parts["metrics"], n), Y))
    return rows


def _alone(
    loop: ClosedLoop, settings: Any, case: Case, ci: CaseInputs, cache: str | None, traces: bool
) -> Row:
    """One case through :func:`symtdc.simulation.simulate`, which locates solver failures."""
    from symtdc.simulation import simulate

    s, ref, p = case_settings(settings, ci), ci.reference or loop.reference, ci.gains.pack()
    return single_row(case, lambda: simulate(loop.controller, loop.model, ci.params, s, ref, p=p,
                                             cache=cache), traces)  # fmt: skip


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


def _inputs(
    loop: ClosedLoop, ci: CaseInputs, k: int, m: int, refs: dict[Any, np.ndarray] | None = None
) -> np.ndarray:
    """Inputs of samples k .. k+m-1 of a case; ``refs`` holds reference samples by
    reference, for the cases of one chunk that share them."""
    from symtdc.simulation.loop import reference_samples

    values = None
    if refs is not None:
        key = _reference_key(ci)
        if key not in refs:
            t = np.arange(k, k + m) * loop.settings.h
            refs[key] = reference_samples(ci.reference or loop.reference, t)
        values = refs[key]
    return loop.inputs(
        slice(k, k + m),
        reference=ci.reference,
        seed=ci.seed,
        noise_std=ci.noise_std,
        encoder_counts=ci.encoder_counts,
        reference_values=values,
    )
