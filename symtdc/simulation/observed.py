"""The closed-loop step with a run's bookkeeping inside it: metrics and divergence test.

``observed(s, u, p, theta, acc, limit) -> (s_next, trace, acc_next, bad)``: one sample of
the closed loop (:mod:`symtdc.simulation.loop`), the running metrics after it
(:func:`symtdc.simulation.metrics.accumulate`, the one definition of the metrics) and
``bad`` = 1 when the sample's state is non-finite or beyond ``limit`` (|q|, |dq|) or its
torque is not finite, the test :func:`symtdc.simulation.run` applies. A bad sample is
not counted: the driver in :mod:`symtdc.simulation.native` stops before it.

Compiled with its C loop, it runs a whole horizon, or a whole sweep case, without
returning to Python between samples.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from symtdc.simulation.loop import ClosedLoop
from symtdc.simulation.metrics import accumulate, metric_layout


def sample_is_good(loop: ClosedLoop, trace: Any, limit: Any) -> Any:
    """1 when a trace column's |q| and |dq| are within ``limit`` and its torque is finite
    (0 for NaN: comparisons with NaN are false): the divergence test of every run."""
    tr = loop.trace
    good = ca.SX(1) if isinstance(trace, ca.SX) else ca.MX(1)
    for x in ca.vertsplit(ca.vertcat(trace[tr.slice("q")], trace[tr.slice("dq")])):
        good = ca.logic_and(good, ca.fabs(x) <= limit)
    for x in ca.vertsplit(trace[tr.slice("tau")]):
        good = ca.logic_and(good, ca.fabs(x) < ca.inf)
    return good


def observed_step(loop: ClosedLoop) -> ca.Function:
    """The step of ``loop`` with the metrics and the divergence test (module docstring)."""
    st = loop.step
    n = loop.controller.n
    # an MX step (a split plant, many links) stays MX, so its calls stay calls
    sym = ca.SX.sym if st.is_a("SXFunction") else ca.MX.sym
    ins = [sym(st.name_in(i), st.sparsity_in(i)) for i in range(st.n_in())]
    acc = sym("acc", metric_layout(n).size)
    limit = sym("limit")
    s_next, trace = st.call(ins)
    tr = loop.trace
    good = sample_is_good(loop, trace, limit)
    acc_next = accumulate(acc, trace[tr.slice("qd")] - trace[tr.slice("q")], trace[tr.slice("tau")])
    return ca.Function(
        "observed_step",
        [*ins, acc, limit],
        [s_next, trace, acc_next, ca.logic_not(good)],
        [*st.name_in(), "acc", "limit"],
        ["s_next", "trace", "acc_next", "bad"],
        {"cse": True} if st.is_a("SXFunction") else {},
    )


class StepFailedError(RuntimeError):
    """A variable-step solver gave up over a sample: ``done`` samples before it ran."""

    def __init__(self, done: int, why: str) -> None:
        super().__init__(why)
        self.done, self.why = done, why


class CasadiLoop:
    """The C loop's interface (:meth:`~symtdc.simulation.native.NativeLoop.run`) in
    CasADi: the observed step's ``mapaccum`` over ``samples`` per call, with the state
    and the metrics accumulated, interpreted or JIT-compiled (``settings.jit``). It serves
    the runs that are not compiled, the variable-step integrators among them: when the
    solver fails within a call, the samples are stepped one at a time to find the one
    over which it failed (:class:`StepFailedError`)."""

    def __init__(self, loop: ClosedLoop, samples: int) -> None:
        from symtdc.simulation.loop import JIT_OPTIONS

        self.step = observed_step(loop)
        self.samples, self.ny = samples, loop.trace.size
        H = self.step.mapaccum("chunk", samples, [0, 4], [0, 2])
        if loop.settings.jit:
            ins = [ca.MX.sym(H.name_in(i), H.sparsity_in(i)) for i in range(H.n_in())]
            H = ca.Function("chunk_jit", ins, H.call(ins), H.name_in(), H.name_out(), JIT_OPTIONS)
        self.chunk = H

    def run(
        self,
        s: np.ndarray,
        U: np.ndarray,
        p: np.ndarray,
        theta: np.ndarray,
        limit: np.ndarray,
        acc: np.ndarray,
        Y: np.ndarray | None = None,
        first: int = 0,
        every: int = 1,
    ) -> int:
        """As :meth:`NativeLoop.run <symtdc.simulation.native.NativeLoop.run>`: the
        samples of ``U`` (at most ``samples`` of them) from ``s``, which is updated in
        place with ``acc``; returns the number of good samples.

        Raises
        ------
        StepFailedError
            If the solver failed over a sample (``s``, ``acc`` and ``Y`` then hold the
            samples before it).
        """
        m = U.shape[1]
        padded = np.hstack([U, np.repeat(U[:, -1:], self.samples - m, axis=1)])  # dropped
        try:
            S, T, A, B = (np.asarray(a) for a in self.chunk(s, padded, p, theta, acc, limit))
            failed = None
        except RuntimeError:
            S, T, A, B, failed = self._one_by_one(s, U, p, theta, acc, limit)
        ran = m if failed is None else failed[0]
        bad = np.flatnonzero(B[0, :ran]) if ran else np.zeros(0, dtype=int)
        done = int(bad[0]) if bad.size else ran
        if done:
            s[:], acc[:] = S[:, done - 1], A[:, done - 1]
        if Y is not None and done > first:
            kept = T[:, first:done:every]
            Y[:, : kept.shape[1]] = kept
        if failed is not None and not bad.size:
            raise StepFailedError(done, failed[1])
        return done

    def _one_by_one(
        self, s: np.ndarray, U: np.ndarray, p: Any, theta: Any, acc: np.ndarray, limit: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, str] | None]:
        """The samples one call each, up to the first over which the solver fails (its
        index and the solver's last line of message)."""
        cols: list[list[np.ndarray]] = [[np.zeros((n, 0))] for n in (s.size, self.ny, acc.size, 1)]
        s_k, a_k, failed = s, acc, None
        for j in range(U.shape[1]):
            try:
                out = [np.asarray(x) for x in self.step(s_k, U[:, j], p, theta, a_k, limit)]
            except RuntimeError as exc:
                lines = str(exc).strip().splitlines()
                failed = (j, lines[-1] if lines else "no message")
                break
            for c, x in zip(cols, out, strict=True):
                c.append(x.reshape(-1, 1))
            s_k, a_k = out[0].ravel(), out[2].ravel()
        S, T, A, B = (np.hstack(c) for c in cols)
        return S, T, A, B, failed  # no failure: the chunk failed, its samples did not


__all__ = ["CasadiLoop", "StepFailedError", "observed_step", "sample_is_good"]
