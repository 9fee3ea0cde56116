"""The run metrics, defined once: an accumulator table, its update and one finaliser.

Every metric of :data:`METRIC_DOCS` is a function of a few running reductions over the
samples (a min, a max or a sum of a term of e, tau or the change of tau). Each reduction
is one row of :data:`ACCUMULATORS`, and the running state is a flat vector with the
named layout :func:`metric_layout`. From that one table come:

* :func:`accumulate`: one sample, in CasADi, for the observed step of every loop (no
  trajectory leaves it);
* :func:`accumulate_chunk`: m samples at once, in numpy, for the single run and the
  sweep's trace path (:class:`MetricAccumulator`, :func:`compute_metrics`);
* :func:`finalise`: the metrics from the running state, for all three.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np

from symtdc.layout import Field, Layout

METRIC_DOCS: dict[str, str] = {
    "e_abs_min": "min_k |e_i(t_k)| (rad), the lower end of the paper's e_r",
    "e_abs_max": "max_k |e_i(t_k)| (rad), the upper end of the paper's e_r",
    "e_rms": "sqrt(mean_k e_i(t_k)^2) (rad)",
    "tau_abs_max": "max_k |tau_i(t_k)| (N m)",
    "tau_tv": "total variation sum_k |tau_i(t_{k+1}) - tau_i(t_k)| (N m)",
    "tau_chatter": "RMS of the sample-to-sample change tau_i(t_{k+1}) - tau_i(t_k) (N m)",
}


@dataclass(frozen=True)
class Accumulator:
    """One running reduction over the samples, per joint.

    Parameters
    ----------
    name
        Field name in :func:`metric_layout`.
    signal
        ``e``, ``tau``, or ``dtau`` (tau_k - tau_{k-1}, from the second sample on).
    term
        ``abs`` (|x|) or ``sq`` (x^2) of the signal.
    reduce
        ``min``, ``max`` or ``sum`` over the samples.
    """

    name: str
    signal: Literal["e", "tau", "dtau"]
    term: Literal["abs", "sq"]
    reduce: Literal["min", "max", "sum"]


#: The running reductions the metrics are computed from.
ACCUMULATORS: tuple[Accumulator, ...] = (
    Accumulator("e_abs_min", "e", "abs", "min"),
    Accumulator("e_abs_max", "e", "abs", "max"),
    Accumulator("e_sq_sum", "e", "sq", "sum"),
    Accumulator("tau_abs_max", "tau", "abs", "max"),
    Accumulator("dtau_abs_sum", "dtau", "abs", "sum"),
    Accumulator("dtau_sq_sum", "dtau", "sq", "sum"),
)

#: term -> its value; both are >= 0 (so 0 adds nothing to a sum or a max)
_TERMS: dict[str, Callable[[Any], Any]] = {"abs": abs, "sq": lambda x: x**2}
#: reduce -> (combine two values in CasADi, the numpy ufunc that combines and reduces,
#: its identity: the running value before any sample)
_REDUCE: dict[str, tuple[Callable[..., Any], np.ufunc, float]] = {
    "min": (ca.fmin, np.minimum, np.inf),
    "max": (ca.fmax, np.maximum, -np.inf),
    "sum": (operator.add, np.add, 0.0),
}


@functools.cache
def metric_layout(n: int) -> Layout:
    """Layout of the running state: each accumulator, the last torque, the sample count."""
    return Layout(
        (
            *(
                Field(a.name, n, description=f"{a.reduce} of {a.term}({a.signal})")
                for a in ACCUMULATORS
            ),
            Field("tau_last", n, description="torque of the last sample (N m)"),
            Field("count", 1, description="samples accumulated"),
        )
    )


@functools.cache
def _slices(n: int) -> dict[str, slice]:
    lay = metric_layout(n)
    return {f: lay.slice(f) for f in lay.names}


def initial(n: int) -> np.ndarray:
    """The running state before any sample: each reduction at its identity (+inf for a
    min, -inf for a max, 0 for a sum), the last torque and the count at 0."""
    lay = metric_layout(n)
    out = np.zeros(lay.size)
    for a in ACCUMULATORS:
        out[lay.slice(a.name)] = _REDUCE[a.reduce][2]
    return out


def accumulate(acc: Any, e: Any, tau: Any) -> Any:
    """The running state after one more sample (CasADi expressions, n-vectors e, tau).

    Each reduction starts at its identity (:func:`initial`), so the first sample needs
    no branch of its own: min(+inf, x) = max(-inf, x) = 0 + x = x exactly. The first
    sample has no change of tau: a sum of dtau terms adds the term times 0 (finite and
    >= 0 in every sample that counts, so the product is 0), later ones times 1. That is
    the arithmetic of choosing a branch with ``if_else``, without computing both
    branches in every sample, which the generated C does (docs/performance.md).
    """
    lay = metric_layout(e.numel())
    old = {f: acc[lay.slice(f)] for f in lay.names}
    count = old["count"]
    seen = count > 0.5  # a sample before this one: tau_last is a torque
    signals = {"e": e, "tau": tau, "dtau": tau - old["tau_last"]}
    new = {}
    for a in ACCUMULATORS:
        term = _TERMS[a.term](signals[a.signal])
        combine = _REDUCE[a.reduce][0]
        if a.signal != "dtau":
            new[a.name] = combine(old[a.name], term)
        elif a.reduce == "sum":
            new[a.name] = old[a.name] + term * seen
        else:  # a min or max of dtau starts at the second sample
            new[a.name] = ca.if_else(seen, combine(old[a.name], term), old[a.name])
    new["tau_last"] = tau
    new["count"] = count + 1
    return ca.vertcat(*(new[f] for f in lay.names))


def accumulate_chunk(acc: np.ndarray, e: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The running state after m more samples, given as (m, n) arrays of e and tau."""
    m, n = e.shape
    if m == 0:
        return acc
    at = _slices(n)
    old = {k: acc[s] for k, s in at.items()}
    first = old["count"][0] < 0.5
    joined = tau if first else np.vstack([old["tau_last"][None, :], tau])
    # a torque near the float range (KP = 1e300) squares or differences to inf: that is
    # the metric's value, as in the compiled loop and CasADi, not a warning to print
    with np.errstate(over="ignore", invalid="ignore"):
        return _accumulated(acc, old, at, first, e, tau, np.diff(joined, axis=0), m)


def _accumulated(
    acc: np.ndarray,
    old: dict[str, np.ndarray],
    at: dict[str, slice],
    first: bool,
    e: np.ndarray,
    tau: np.ndarray,
    dtau: np.ndarray,
    m: int,
) -> np.ndarray:
    signals = {"e": e, "tau": tau, "dtau": dtau}
    out = np.empty_like(acc)
    terms: dict[tuple[str, str], np.ndarray] = {}
    for a in ACCUMULATORS:
        ufunc = _REDUCE[a.reduce][1]
        key = (a.signal, a.term)
        if key not in terms:  # |e| serves its min and its max
            terms[key] = _TERMS[a.term](signals[a.signal])
        rows = terms[key]
        if rows.shape[0] == 0:  # one sample so far: no change of tau yet
            out[at[a.name]] = old[a.name]
            continue
        part = ufunc.reduce(rows, axis=0)
        out[at[a.name]] = part if first else ufunc(old[a.name], part)
    out[at["tau_last"]] = tau[-1]
    out[at["count"]] = old["count"] + m
    return out


def finalise(acc: np.ndarray, n: int) -> dict[str, list[float]]:
    """Per-joint metrics of :data:`METRIC_DOCS` from the running state (NaN before any
    sample; ``tau_chatter`` needs two)."""
    a = metric_layout(n).unpack(np.asarray(acc, dtype=float).ravel())
    count = float(a["count"][0])
    if count < 1:
        return {k: [float("nan")] * n for k in METRIC_DOCS}
    return {
        "e_abs_min": a["e_abs_min"].tolist(),
        "e_abs_max": a["e_abs_max"].tolist(),
        "e_rms": np.sqrt(a["e_sq_sum"] / count).tolist(),
        "tau_abs_max": a["tau_abs_max"].tolist(),
        "tau_tv": a["dtau_abs_sum"].tolist(),
        "tau_chatter": (
            np.sqrt(a["dtau_sq_sum"] / (count - 1)) if count > 1 else np.full(n, np.nan)
        ).tolist(),
    }


def compute_metrics(e: np.ndarray, tau: np.ndarray) -> dict[str, list[float]]:
    """Per-joint metrics of :data:`METRIC_DOCS` from (N, n) arrays of e and tau."""
    n = e.shape[1]
    return finalise(accumulate_chunk(initial(n), e, tau), n)


class MetricAccumulator:
    """The metrics of :data:`METRIC_DOCS`, accumulated chunk by chunk.

    Equal to :func:`compute_metrics` on the concatenated arrays; used so that a long run
    can keep only some samples while its metrics see every one.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.state = initial(n)

    @property
    def count(self) -> int:
        """Samples added so far."""
        return round(float(self.state[metric_layout(self.n).slice("count")][0]))

    def add(self, e: np.ndarray, tau: np.ndarray) -> None:
        """Add (m, n) arrays of e and tau for the next m samples."""
        self.state = accumulate_chunk(self.state, e, tau)

    def metrics(self) -> dict[str, list[float]]:
        """Per-joint metrics so far (NaN before any sample)."""
        return finalise(self.state, self.n)
