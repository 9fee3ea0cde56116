"""The result of a closed-loop run: signals by name, plot, CSV and JSON, and the run
metrics, defined once: an accumulator table, its update and one finaliser.

Every metric of :data:`METRIC_DOCS` is a function of a few running reductions over the
samples (a min, a max or a sum of a term of e, tau or the change of tau). Each reduction
is one row of :data:`ACCUMULATORS`, and the running state is a flat vector with the
named layout :func:`metric_layout`. From that one table come:

* :func:`accumulate`: one sample, in CasADi, for the observed step of every loop (no
  trajectory leaves it), and folded over m samples at once for arrays of e and tau
  (:func:`accumulate_chunk`, :class:`MetricAccumulator`, :func:`compute_metrics`);
* :func:`finalise`: the metrics from the running state.
"""

from __future__ import annotations

import csv
import functools
import json
import operator
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import casadi as ca
import numpy as np

from symtdc._outputs import atomic_open, plain, write_atomic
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
#: reduce -> (combine two values in CasADi, its identity: the running value before any
#: sample)
_REDUCE: dict[str, tuple[Callable[..., Any], float]] = {
    "min": (ca.fmin, np.inf),
    "max": (ca.fmax, -np.inf),
    "sum": (operator.add, 0.0),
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


def initial(n: int) -> np.ndarray:
    """The running state before any sample: each reduction at its identity (+inf for a
    min, -inf for a max, 0 for a sum), the last torque and the count at 0."""
    lay = metric_layout(n)
    out = np.zeros(lay.size)
    for a in ACCUMULATORS:
        out[lay.slice(a.name)] = _REDUCE[a.reduce][1]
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


#: samples per call of a folded update, at most (a fold's build time grows faster than m)
FOLD_BLOCK = 1024


@functools.lru_cache(maxsize=64)
def _fold(n: int, m: int) -> ca.Function:
    """:func:`accumulate` folded over m samples: ``(acc, E, TAU) -> acc``, E and TAU (n, m)."""
    acc, e, tau = ca.SX.sym("acc", metric_layout(n).size), ca.SX.sym("e", n), ca.SX.sym("tau", n)
    return ca.Function("accumulate", [acc, e, tau], [accumulate(acc, e, tau)]).fold(m)


def accumulate_chunk(acc: np.ndarray, e: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The running state after m more samples, given as (m, n) arrays of e and tau: the
    one update, :func:`accumulate`, folded over them (in blocks of a power of two)."""
    m, n = e.shape
    k = 0
    while k < m:
        b = min(1 << ((m - k).bit_length() - 1), FOLD_BLOCK)
        acc = np.asarray(_fold(n, b)(acc, e[k : k + b].T, tau[k : k + b].T)).ravel()
        k += b
    return acc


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


def finite_or_null(obj: Any) -> Any:
    """Replace NaN and infinities by None, so the JSON is valid JSON (:func:`plain`)."""
    return plain(obj, finite=True)


@dataclass(frozen=True)
class SimulationResult:
    """Samples t_k, k = 0 .. N-1, and everything measured at them.

    Attributes
    ----------
    t
        Sample times (s), shape (N,).
    signals
        ``q``, ``dq``, ``tau``, ``qd``, ``e`` (= qd - q) and ``q_meas``, each (N, n).
    z
        Controller memory entering each step, by z field name, each (N, size).
    z_entries
        Flat entry names of z (``tau_hist_1`` ...), the CSV column names.
    metrics
        Per-joint metrics, see :data:`METRIC_DOCS`.
    settings
        Everything that produced the run (controller, gains, model, parameters, ...).
    diverged_at
        Time of the first bad sample when the run diverged, else None.
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    z: dict[str, np.ndarray]
    z_entries: list[str]
    metrics: dict[str, list[float]]
    settings: dict[str, Any]
    diverged_at: float | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.signals["q"].shape[1])

    def __getitem__(self, name: str) -> np.ndarray:
        """A signal (``"q"``), a z field (``"tau_hist"``) or one z entry (``"tau_hist_2"``).

        Signals and fields are (N, width) arrays; a single entry is an (N,) array.
        """
        if name in self.signals:
            return self.signals[name]
        if name in self.z:
            return self.z[name]
        entry = name.removeprefix("z.")
        if entry in self.z_entries:
            k = self.z_entries.index(entry)
            return np.hstack(list(self.z.values()))[:, k]
        raise KeyError(
            f"no signal {name!r}; have {sorted(self.signals)}, z fields {sorted(self.z)} "
            f"and z entries {self.z_entries}"
        )

    def columns(self) -> tuple[list[str], np.ndarray]:
        """CSV header and the (N, columns) data matrix."""
        names = ["t"]
        blocks = [self.t[:, None]]
        for key in ("q", "dq", "tau", "qd", "e", "q_meas"):
            names += [f"{key}_{i + 1}" for i in range(self.n)]
            blocks.append(self.signals[key])
        names += [f"z.{nm}" for nm in self.z_entries]
        blocks += [self.z[k] for k in self.z]
        return names, np.hstack(blocks) if blocks else np.zeros((0, 0))

    def to_csv(self, path: str | Path) -> Path:
        """Write every signal and z entry, one row per sample."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        names, data = self.columns()
        with atomic_open(path, "w", newline="") as fh:  # whole, or not at all
            w = csv.writer(fh)
            w.writerow(names)
            w.writerows([repr(float(x)) for x in row] for row in data)
        return path

    def summary(self) -> dict[str, Any]:
        """Plain-JSON summary: metrics, divergence and settings (no trajectory)."""
        return {
            "metrics": self.metrics,
            "metric_definitions": METRIC_DOCS,
            "diverged": self.diverged_at is not None,
            "diverged_at": self.diverged_at,
            "samples": int(self.t.size),
            "settings": self.settings,
        }

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`summary` as JSON."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(finite_or_null(self.summary()), indent=2, allow_nan=False) + "\n"
        return write_atomic(path, text)

    def plot(self, path: str | Path | None = None, title: str | None = None) -> Any:
        """Position tracking, tracking error and torque against time.

        Returns the matplotlib Figure; writes a PNG when ``path`` is given.
        """
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        for i in range(self.n):
            line = axes[0].plot(self.t, self.signals["q"][:, i], label=f"q{i + 1}")[0]
            axes[0].plot(
                self.t,
                self.signals["qd"][:, i],
                "--",
                color=line.get_color(),
                label=f"q{i + 1} desired",
            )
            axes[1].plot(self.t, self.signals["e"][:, i], label=f"e{i + 1}")
            axes[2].plot(self.t, self.signals["tau"][:, i], label=f"tau{i + 1}")
        for ax, lab in zip(
            axes, ("position (rad)", "error e = qd - q (rad)", "torque (N m)"), strict=True
        ):
            ax.set_ylabel(lab)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize="small", ncol=min(self.n, 4))
        axes[-1].set_xlabel("t (s)")
        ctrl = self.settings.get("controller", {}).get("name", "?")
        model = self.settings.get("model", {}).get("name", "?")
        head = title or f"{ctrl} on model '{model}'"
        if self.diverged_at is not None:
            head += f" (diverged at t = {self.diverged_at:.4g} s)"
        fig.suptitle(head)
        fig.tight_layout()
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_open(path, "wb") as fh:
                fig.savefig(fh, dpi=120, format=Path(path).suffix.lstrip(".").lower() or "png")
            plt.close(fig)
        return fig
