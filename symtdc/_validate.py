"""Input checked before any work: each value, and what a run may cost.

Every value check (:func:`vector`, :func:`scalar`, :func:`diagonal`, :func:`positive_int`,
shared by the parameter and gain dataclasses) names the argument, shows what it received
and what it expected.

Limits on what one run may cost (:data:`LIMITS`), each of which can be raised: an input
a user can type in a few characters (``--links 100``, ``--delay-steps 100000``, ``--time
1e6``, ``--substeps 100000000``, ``--popsize 100000``) can ask for hours of symbolic
work, of running, or more memory than the machine has.
Each such cost is estimated from the inputs and refused above a limit, with a message
naming the estimate, the limit and the environment variable that raises it. The
estimates come from measurements on the development machine (docs/performance.md and
docs/simulation.md, "Limits"); they are meant to be right within a factor of two, not
exact.

======================  ===========================  ==========  ============================
limit                   environment variable         default     estimate
======================  ===========================  ==========  ============================
symbolic build time     SYMTDC_MAX_BUILD_S           60 s        0.45 s x (n / 12)^2.7, and
                                                                 0.36 ms per RK4 substep
delay-line entries d n  SYMTDC_MAX_DELAY_ENTRIES     1024        ~1 MB and ~20 ms build each
kept samples            SYMTDC_MAX_KEPT_MB           2048 MB     16 (16 n + 1) B per sample
time of one run         SYMTDC_MAX_RUN_S             600 s       N (m + 4) 2.5 us (n / 2)^1.6
tde check time          SYMTDC_MAX_CHECK_S           120 s       70 K (7 + 0.33 n^2) us
tune time               SYMTDC_MAX_TUNE_S            14400 s     runs x one run / workers
======================  ===========================  ==========  ============================

N samples, m RK4 substeps per sample, n joints, K configurations a Lemma 2 check samples.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from symtdc.errors import DimensionError, ParameterError

Vector = tuple[float, ...]


def _as_array(name: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}: cannot read {value!r} as numbers ({exc})") from None
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: values must be finite, got {arr.tolist()}")
    return arr


def vector(name: str, value: object, *, n: int | None = None, sign: str = "any") -> Vector:
    """Validate a 1-D vector of finite numbers.

    Parameters
    ----------
    name
        Argument name used in error messages.
    value
        Scalar or sequence.
    n
        Required length, or ``None`` for any length >= 1.
    sign
        ``"positive"``, ``"nonnegative"`` or ``"any"``.
    """
    if isinstance(value, (tuple, list)) and value and all(type(x) in (float, int) for x in value):
        # plain numbers (every dataclass copy in a sweep): the same checks without numpy
        vals = tuple(float(x) for x in value)
        if not all(math.isfinite(x) for x in vals):
            raise ParameterError(f"{name}: values must be finite, got {list(vals)}")
    else:
        arr = np.atleast_1d(_as_array(name, value))
        if arr.ndim != 1 or arr.size == 0:
            raise DimensionError(f"{name}: expected a vector, got shape {arr.shape}")
        vals = tuple(arr.tolist())
    if n is not None and len(vals) != n:
        raise DimensionError(f"{name}: expected {n} values (one per joint), got {len(vals)}")
    _check_sign(name, vals, sign)
    return vals


def scalar(name: str, value: object, *, sign: str = "any") -> float:
    """Validate one finite number."""
    arr = _as_array(name, value)
    if arr.size != 1:
        raise DimensionError(f"{name}: expected one number, got shape {arr.shape}")
    x = float(arr.reshape(()))
    _check_sign(name, (x,), sign)
    return x


def diagonal(name: str, value: object, *, positive_definite: bool = True) -> Vector:
    """Validate a diagonal matrix given as its diagonal or as a square matrix.

    A square matrix with non-zero off-diagonal entries is rejected, as is a diagonal that
    is not positive when ``positive_definite`` is set.
    """
    arr = _as_array(name, value)
    if arr.ndim == 2:
        if arr.shape[0] != arr.shape[1]:
            raise DimensionError(
                f"{name}: expected a square diagonal matrix, got shape {arr.shape}"
            )
        off = arr - np.diag(np.diag(arr))
        if np.any(off != 0.0):
            raise ParameterError(
                f"{name}: must be diagonal, got off-diagonal entries {off[off != 0].tolist()}"
            )
        arr = np.diag(arr)
    d = vector(name, arr, sign="any" if positive_definite else "nonnegative")
    if positive_definite and any(x <= 0 for x in d):
        raise ParameterError(
            f"{name}: must be positive definite (all diagonal entries > 0), "
            f"got diagonal {arr.tolist()}"
        )
    return d


def same_length(owner: str, **vectors: Sequence[float]) -> int:
    """Check that named vectors share one length and return it."""
    lengths = {k: len(v) for k, v in vectors.items()}
    if len(set(lengths.values())) != 1:
        raise DimensionError(f"{owner}: all per-joint vectors must have one length, got {lengths}")
    return next(iter(lengths.values()))


def positive_int(name: str, value: object) -> int:
    """Validate an integer >= 1 (a float like 2.0 is accepted, 1.5 is not)."""
    try:
        f = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        f = math.nan
    if isinstance(value, bool) or not math.isfinite(f) or f != int(f) or f < 1:
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}")
    return int(f)


def _check_sign(name: str, vals: tuple[float, ...], sign: str) -> None:
    shown = vals[0] if len(vals) == 1 else list(vals)
    if sign == "positive" and any(x <= 0 for x in vals):
        raise ParameterError(f"{name}: must be > 0, got {shown}")
    if sign == "nonnegative" and any(x < 0 for x in vals):
        raise ParameterError(f"{name}: must be >= 0, got {shown}")


@dataclass(frozen=True)
class Limit:
    """One limit: its default, and the environment variable that overrides it."""

    name: str
    env: str
    default: float
    unit: str

    def value(self) -> float:
        """The limit in force (the environment's, if set to a positive number)."""
        text = os.environ.get(self.env)
        if text is None:
            return self.default
        try:
            x = float(text)
        except ValueError:
            raise ParameterError(f"{self.env}: expected a number, got {text!r}") from None
        if not x > 0:
            raise ParameterError(f"{self.env}: expected a positive number, got {text!r}")
        return x

    def how_to_raise(self) -> str:
        """The phrase that tells a user how to lift the limit."""
        return f"set {self.env} to raise the limit of {self.value():g} {self.unit}"


#: every limit, declared once
LIMITS: dict[str, Limit] = {
    "build": Limit("symbolic build time", "SYMTDC_MAX_BUILD_S", 60.0, "s"),
    "delay": Limit("delay-line entries", "SYMTDC_MAX_DELAY_ENTRIES", 1024.0, "entries"),
    "kept": Limit("memory of kept samples", "SYMTDC_MAX_KEPT_MB", 2048.0, "MB"),
    "run": Limit("time of one run", "SYMTDC_MAX_RUN_S", 600.0, "s"),
    "check": Limit("time of a tde check", "SYMTDC_MAX_CHECK_S", 120.0, "s"),
    "tune": Limit("time of a tune", "SYMTDC_MAX_TUNE_S", 14400.0, "s"),
}

#: build time of one RK4 substep of the plant's sample (s): the sample Function holds one
#: call per substep (--substeps 32768 built in 12.8 s on 2 links, 1 sample)
SUBSTEP_BUILD_S = 3.6e-4
#: interpreted time of one RK4 substep of a 2-link arm (s); the controller's step costs
#: about four substeps (measured: 2.4 us per substep at --substeps 1024, 15 us at 6
#: links, 43 us at 12; 0.18 s per 10 s run at the default 4 substeps in a tune)
STEP_S = 2.5e-6
#: compiled runs (--compiled, native sweeps) take about this fraction of the time
#: (0.5 us per substep measured at --substeps 512)
COMPILED_FACTOR = 0.2
#: evaluations of the norm over every sample in a Lemma 2 check (the search for the
#: passing scale and the refinements; 65 counted at n = 4)
TDE_EVALS = 70


def build_seconds(n: int) -> float:
    """Estimated symbolic build time (s) of an n-link Lagrange closed loop.

    Fitted to the closed-form arm (docs/models.md) with the controller's and the
    metrics' steps built: 0.42 s measured at n = 12, 1.5 s at n = 20, 2.7 s at n = 24
    (estimated 0.45, 1.8, 2.9 s), growing as n^2.7.
    """
    return 0.45 * (n / 12.0) ** 2.7


def check_build(n: int) -> None:
    """Refuse an arm whose closed loop would take too long to build."""
    limit = LIMITS["build"]
    est = build_seconds(n)
    if est > limit.value():
        largest = math.floor(12.0 * (limit.value() / 0.45) ** (1 / 2.7))
        raise ParameterError(
            f"links: n = {n} would take about {_duration(est)} to build symbolically "
            f"(estimated 0.45 s x (n/12)^2.7; n <= {largest} builds within "
            f"{limit.value():g} s); {limit.how_to_raise()}"
        )


def check_delay(delay_steps: int, n: int, samples: int, h: float) -> None:
    """Refuse a delay longer than the horizon, or a delay line too large to build."""
    if delay_steps > samples:
        raise ParameterError(
            f"delay_steps (--delay-steps): L = d h = {delay_steps * h:g} s is longer than "
            f"the horizon {samples * h:g} s ({samples} samples); the estimate would never "
            "see a delayed sample"
        )
    limit = LIMITS["delay"]
    entries = delay_steps * n
    if entries > limit.value():
        raise ParameterError(
            f"delay_steps (--delay-steps): d = {delay_steps} keeps d x n = {entries} past "
            f"samples in the controller's state (about 1 MB of memory and 20 ms of build "
            f"each); for a longer delay L = d h use a larger --step, or "
            f"{limit.how_to_raise()}"
        )


def check_kept(samples: int, log_every: int, n: int, h: float) -> None:
    """Refuse a run whose kept samples would not fit, naming the ``--log-every`` that does.

    A kept sample holds every logged signal as float64: at most 16 n + 1 numbers (the
    velocity-free controller logs 14.5 n), twice while the chunks are joined.
    """
    limit = LIMITS["kept"]
    kept = math.ceil(samples / log_every)
    est = kept * 8 * (16 * n + 1) * 2
    cap = limit.value() * 2**20
    if est > cap:
        need = math.ceil(log_every * est / cap)
        raise ParameterError(
            f"time: {samples * h:g} s keeps {kept} samples, about "
            f"{_size(est)} of memory (limit {limit.value():g} MB); keep fewer with "
            f"--log-every {need} or more, or {limit.how_to_raise()}"
        )


def check_substeps(substeps: int) -> None:
    """Refuse a sample Function with too many RK4 substeps to build."""
    limit = LIMITS["build"]
    est = SUBSTEP_BUILD_S * substeps
    if est > limit.value():
        raise ParameterError(
            f"substeps (--substeps): m = {substeps} RK4 steps per sample would take about "
            f"{_duration(est)} to build ({SUBSTEP_BUILD_S * 1e3:g} ms each; "
            f"m <= {math.floor(limit.value() / SUBSTEP_BUILD_S)} builds within "
            f"{limit.value():g} s); use a smaller --step instead, or {limit.how_to_raise()}"
        )


def run_seconds(samples: int, substeps: int, n: int, compiled: bool = False) -> float:
    """Estimated time (s) of one closed-loop run: N samples of m RK4 substeps, n joints."""
    per = samples * (substeps + 4) * STEP_S * (max(n, 2) / 2.0) ** 1.6
    return per * (COMPILED_FACTOR if compiled else 1.0)


def check_run(samples: int, substeps: int, n: int, compiled: bool = False) -> None:
    """Refuse one run (``simulate``, one sweep case) that would run too long."""
    check_substeps(substeps)
    limit = LIMITS["run"]
    est = run_seconds(samples, substeps, n, compiled)
    if est > limit.value():
        raise ParameterError(
            f"time: {samples} samples of {substeps} RK4 substeps on {n} joints would run "
            f"about {_duration(est)} (estimated {STEP_S * 1e6:g} us x N (m + 4) (n/2)^1.6"
            f"{', x ' + format(COMPILED_FACTOR, 'g') + ' compiled' if compiled else ''}); "
            f"shorten --time or lower --substeps, or {limit.how_to_raise()}"
        )


def tde_check_seconds(configurations: int, n: int) -> float:
    """Estimated time (s) of a Lemma 2 check over ``configurations`` samples of q."""
    return TDE_EVALS * configurations * (7.0 + 0.33 * n * n) * 1e-6


def check_tde(time: float, step: float, samples: int, n: int) -> None:
    """Refuse a ``tde check`` whose samples would take too long to evaluate: the
    trajectory's at ``step`` over ``time``, ``samples`` in the box and its corners (those
    of boxes up to 10 joints). Bad numbers are left to :class:`symtdc.lemma2.Region`."""
    if not (math.isfinite(time) and math.isfinite(step) and min(time, step) > 0 and samples >= 0):
        return
    configurations = round(time / step) + 1 + samples + 1 + (2**n if n <= 10 else 0)
    limit = LIMITS["check"]
    est = tde_check_seconds(configurations, n)
    if est > limit.value():
        raise ParameterError(
            f"tde check: {configurations} configurations of {n} joints would take about "
            f"{_duration(est)} ({TDE_EVALS} evaluations of the norm at (7 + 0.33 n^2) us "
            "per configuration); sample fewer (--samples, a larger --step or a shorter "
            f"--time), or {limit.how_to_raise()}"
        )


def check_tune(runs: int, one_run_s: float, workers: int) -> None:
    """Refuse a tune whose runs (population x free gains x (generations + 1) x
    scenarios) would take too long on ``workers`` processes."""
    limit = LIMITS["tune"]
    est = runs * one_run_s / max(workers, 1)
    if est > limit.value():
        raise ParameterError(
            f"tune: {runs} runs of about {one_run_s:.2g} s each on {workers} worker(s) "
            f"would take about {_duration(est)}; lower --popsize or --generations, or "
            f"{limit.how_to_raise()}"
        )


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.0f} h"


def _size(b: float) -> str:
    return f"{b / 2**30:.1f} GB" if b >= 2**30 else f"{b / 2**20:.0f} MB"
