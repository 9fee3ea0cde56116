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


__all__ = ["observed_step", "sample_is_good"]
