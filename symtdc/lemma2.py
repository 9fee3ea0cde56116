"""Lemma 2's TDE condition ‖I − M(q)⁻¹ M̄‖₂ < 1, checked over a trajectory and a box.

The time-delay estimate of eq. (3) is stable when the spectral norm of I − M(q)⁻¹ M̄ stays
below one wherever the arm goes (Lemma 2). :func:`check_lemma2` evaluates it over the
reference trajectory q_d(t) and over a joint box, refines the worst point by a local
search, and answers two design questions:

* the scale factors s for which s·M̄ passes: the worst norm is a convex function of s
  with value 1 at s = 0, so the passing set is an interval (0, s_max), or empty;
* the diagonal M̄ that minimises the worst norm: a convex problem (the norm is convex in
  M̄), solved with cvxpy and Clarabel on the sampled configurations and re-evaluated in
  numpy on every sample.

Only the inertia matrix of the model is used, so any :class:`RobotModel` works. See
docs/tde.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from symtdc import _validate as v
from symtdc import defaults
from symtdc._outputs import plain, record
from symtdc.errors import ParameterError
from symtdc.models.base import RobotModel
from symtdc.options import option
from symtdc.params import ArmParams
from symtdc.reference import Reference

#: the condition is ‖·‖₂ < 1; a worst norm within this of 1 is reported as failing
MARGIN_TOL = 1e-9


@dataclass(frozen=True)
class Region:
    """Where Lemma 2 is checked: the trajectory q_d(t), t ∈ [0, time], and a joint box.

    Parameters
    ----------
    time
        Horizon of the trajectory (s).
    step
        Sampling step of the trajectory (s).
    q_max
        Half-widths of the box |q_i| ≤ q_max_i (rad), one per joint or one for all;
        ``None`` takes the box the trajectory spans: per joint, [min q_d,i, max q_d,i]
        (|q_i| ≤ 1 for q_d = sin 2πt; a robot's band, docs/robots.md).
    samples
        Random configurations drawn in the box (plus its centre and corners, n ≤ 10).
    seed
        Seed of the box samples.
    """

    time: float = option(defaults.TIME, type=float, help="horizon of the trajectory (s)")
    step: float = option(defaults.H, type=float, help="trajectory sampling step (s)")
    q_max: Sequence[float] | None = option(
        None, kind="floats",
        help="box |q_i| <= Q_MAX (rad), one value or one per joint; default the trajectory's",
    )  # fmt: skip
    samples: int = option(2000, type=int, help="random points in the box")
    seed: int = option(0, type=int, help="sampling seed")

    def __post_init__(self) -> None:
        v.scalar("time", self.time, sign="positive")
        v.scalar("step", self.step, sign="positive")
        v.positive_int("samples", self.samples)
        if self.seed < 0:
            raise ParameterError(f"seed: expected an integer >= 0, got {self.seed}")
        if self.q_max is not None:
            object.__setattr__(self, "q_max", v.vector("q_max", self.q_max, sign="nonnegative"))


@dataclass(frozen=True)
class Worst:
    """The largest norm found in one region, and where."""

    norm: float
    q: tuple[float, ...]
    t: float | None  # trajectory time, None in the box


@dataclass(frozen=True)
class Lemma2Report:
    """Outcome of :func:`check_lemma2`.

    Attributes
    ----------
    model, n, Mbar
        What was checked.
    trajectory, box
        Worst norm over the trajectory and over the box, with where it occurs.
    box_q_max
        Largest |q_i| in the box used (rad), per joint.
    box_lo, box_hi
        The box used, per joint (rad).
    best_norm
        Smallest norm over every sample (the fastest TDE loop).
    scale
        (0, s_max): the factors s for which s·M̄ passes; ``None`` when none does.
    optimal_Mbar, optimal_norm
        The diagonal M̄ minimising the worst norm over the samples, and its worst norm
        re-evaluated in numpy; ``None`` when not asked for.
    samples
        Configurations evaluated.
    optimal_status
        The solver's status for ``optimal_Mbar``: ``"optimal"``, or
        ``"optimal_inaccurate"`` when M̄ may be short of the optimum (its norm is still
        exact); ``None`` when not asked for.
    """

    model: str
    n: int
    Mbar: tuple[float, ...]
    trajectory: Worst
    box: Worst
    box_q_max: tuple[float, ...]
    best_norm: float
    scale: tuple[float, float] | None
    optimal_Mbar: tuple[float, ...] | None
    optimal_norm: float | None
    samples: int
    optimal_status: str | None = None
    box_lo: tuple[float, ...] = ()
    box_hi: tuple[float, ...] = ()

    @property
    def worst(self) -> Worst:
        """The worse of the two regions."""
        return self.trajectory if self.trajectory.norm >= self.box.norm else self.box

    @property
    def holds(self) -> bool:
        """Lemma 2's condition holds at every configuration evaluated."""
        return self.worst.norm < 1.0 - MARGIN_TOL

    @property
    def margin(self) -> float:
        """1 − worst norm (negative when the condition fails)."""
        return 1.0 - self.worst.norm

    def summary(self) -> str:
        """One line: holds or fails, the worst norm and where."""
        w = self.worst
        where = f"t = {w.t:.4g} s" if w.t is not None else "in the box"
        q = ", ".join(f"{x:.4g}" for x in w.q)
        verdict = "holds" if self.holds else "FAILS"
        return (
            f"Lemma 2 {verdict} for Mbar = diag{{{', '.join(f'{x:g}' for x in self.Mbar)}}} "
            f"on model {self.model!r}: worst ‖I − M⁻¹M̄‖₂ = {w.norm:.4f} at q = ({q}) {where}"
        )

    def format(self) -> str:
        """The text report of ``symtdc tde check``: :meth:`summary`, the worst points on
        the trajectory and in the box, the box, the margin, the passing scales and the
        optimal diagonal M̄."""

        def vec(x: Sequence[float]) -> str:
            return "(" + ", ".join(f"{v:.4g}" for v in x) + ")"

        lines = [self.summary()]
        for label, w in (("trajectory", self.trajectory), ("box", self.box)):
            where = f"t = {w.t:.4g} s, " if w.t is not None else ""
            lines.append(f"  {label:<10} worst {w.norm:.4f} at {where}q = {vec(w.q)}")
        pairs = zip(self.box_lo, self.box_hi, strict=True)
        box = " x ".join(f"[{a:.4g}, {b:.4g}]" for a, b in pairs)
        lines.append(f"  box        q in {box} rad, {self.samples} samples")
        lines.append(f"  best norm  {self.best_norm:.4f}; margin 1 - worst = {self.margin:.4f}")
        if self.scale is None:
            lines.append("  scale      no factor s makes s*Mbar pass")
        else:
            lines.append(f"  scale      s*Mbar passes for 0 < s < {self.scale[1]:.4g}")
        if self.optimal_Mbar is not None:
            lines.append(
                f"  optimal    Mbar = diag{vec(self.optimal_Mbar)} gives worst "
                f"{self.optimal_norm:.4f}"
            )
            if self.optimal_status != "optimal":
                lines.append(
                    f"             (solver status {self.optimal_status}: this Mbar may be short "
                    "of the optimum; its worst norm above is evaluated exactly)"
                )
        return "\n".join(lines)

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view."""
        box = {"q_max": self.box_q_max, "lo": self.box_lo, "hi": self.box_hi}
        return plain(
            {
                "model": self.model,
                "n": self.n,
                "Mbar": self.Mbar,
                "holds": self.holds,
                "margin": self.margin,
                "worst": record(self.worst),
                "trajectory": record(self.trajectory),
                "box": {**record(self.box), **box},
                "best_norm": self.best_norm,
                "scale_range": self.scale,
                "optimal_Mbar": self.optimal_Mbar,
                "optimal_norm": self.optimal_norm,
                "optimal_status": self.optimal_status,
                "samples": self.samples,
            }
        )


def inertia_at(model: RobotModel, theta: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """M(q, θ) at each row of ``Q`` (k × n) for a packed parameter vector θ, (k, n, n)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    k, n = Q.shape
    out = np.asarray(model.M.map(k)(Q.T, theta))  # n × (n k)
    return out.reshape(n, k, n).transpose(1, 0, 2)


def tde_norms(
    model: RobotModel, params: ArmParams, Mbar: Sequence[float], Q: np.ndarray
) -> np.ndarray:
    """‖I − M(q)⁻¹ diag(M̄)‖₂ at each row of ``Q``."""
    return _norms(np.linalg.inv(inertia_at(model, params.pack(), Q)), np.asarray(Mbar, dtype=float))


def _norms(Minv: np.ndarray, Mbar: np.ndarray) -> np.ndarray:
    n = Minv.shape[-1]
    return np.linalg.norm(np.eye(n) - Minv * Mbar[None, None, :], ord=2, axis=(1, 2))


def trajectory_samples(
    reference: Reference, time: float, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Times and q_d(t) (k × n) at every ``step`` over [0, time]."""
    t = np.linspace(0.0, time, round(time / step) + 1)
    qd = np.asarray(reference.fn.map(t.size)(t[None, :])[0]).T
    return t, qd


def box_samples(
    q_max: Sequence[float], samples: int, seed: int, lo: Sequence[float] | None = None
) -> np.ndarray:
    """Uniform samples of the box |q_i| ≤ q_max_i, with its centre and (n ≤ 10) corners;
    with ``lo``, of the box lo_i ≤ q_i ≤ q_max_i instead."""
    hi = np.asarray(q_max, dtype=float)
    low = -hi if lo is None else np.asarray(lo, dtype=float)
    n = hi.size
    rng = np.random.default_rng(seed)
    mid, half = 0.5 * (low + hi), 0.5 * (hi - low)
    pts = [mid[None, :], rng.uniform(low, hi, size=(samples, n))]
    if n <= 10:
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * n, indexing="ij")).reshape(n, -1).T
        pts.append(mid + corners * half)
    return np.vstack(pts)


def check_lemma2(
    model: RobotModel,
    params: ArmParams,
    Mbar: Sequence[float],
    reference: Reference | None = None,
    region: Region | None = None,
    *,
    optimise: bool = True,
    scales: bool = True,
) -> Lemma2Report:
    """Check Lemma 2 for ``Mbar`` over the trajectory of ``reference`` and a joint box.

    Parameters
    ----------
    model, params
        The arm (only M(q, θ) is used).
    Mbar
        Diagonal of M̄, one positive value per joint.
    reference
        Desired trajectory; default the paper's q_d = sin 2πt on every joint.
    region
        Horizon, sampling and box (:class:`Region`).
    optimise
        Also find the diagonal M̄ that minimises the worst norm (cvxpy + Clarabel).
    scales
        Also find the range of scales s for which s·M̄ passes (``scale``; None without);
        the verdict does not need it (codegen's release gate skips it).

    Raises
    ------
    DimensionError, ParameterError
        For an M̄ of the wrong length or not positive.
    """
    n = model.n
    mbar = np.asarray(v.vector("Mbar", Mbar, n=n, sign="positive"))
    if params.n != n:
        raise ParameterError(f"params: {params.n} joints, model {model.name!r} has {n}")
    region = region or Region()
    reference = reference or Reference.sine(n)
    if reference.n != n:
        raise ParameterError(f"reference: {reference.n} joints, model has {n}")
    t, Qt = trajectory_samples(reference, region.time, region.step)
    if region.q_max is None:
        lo, hi = Qt.min(axis=0), Qt.max(axis=0)
    else:
        if len(region.q_max) not in (1, n):
            raise ParameterError(f"q_max: expected 1 or {n} values, got {len(region.q_max)}")
        hi = np.broadcast_to(np.asarray(region.q_max, dtype=float), (n,)).copy()
        lo = -hi
    Qb = box_samples(hi, region.samples, region.seed, lo)
    theta = params.pack()
    Minv_t = np.linalg.inv(inertia_at(model, theta, Qt))
    Minv_b = np.linalg.inv(inertia_at(model, theta, Qb))
    nt, nb = _norms(Minv_t, mbar), _norms(Minv_b, mbar)
    traj = _refine_trajectory(model, params, mbar, reference, t, nt)
    box = _refine_box(model, params, mbar, Qb, nb, lo, hi)
    refined = np.linalg.inv(inertia_at(model, theta, np.array([traj.q, box.q])))
    Minv = np.concatenate([Minv_t, Minv_b, refined])
    scale = scale_range(Minv, mbar) if scales else None
    opt_mbar = opt_norm = opt_status = None
    if optimise:
        opt, opt_status = best_diagonal_solve(Minv)
        opt_mbar = tuple(float(x) for x in opt)
        opt_norm = float(_norms(Minv, opt).max())
    return Lemma2Report(
        model=model.name,
        n=n,
        Mbar=tuple(float(x) for x in mbar),
        trajectory=traj,
        box=box,
        box_q_max=tuple(float(x) for x in np.maximum(np.abs(lo), np.abs(hi))),
        best_norm=float(min(nt.min(), nb.min())),
        scale=scale,
        optimal_Mbar=opt_mbar,
        optimal_norm=opt_norm,
        samples=int(nt.size + nb.size),
        optimal_status=opt_status,
        box_lo=tuple(float(x) for x in lo),
        box_hi=tuple(float(x) for x in hi),
    )


def _refine_trajectory(model, params, mbar, reference, t, nt) -> Worst:  # type: ignore[no-untyped-def]
    """The worst trajectory sample, refined in t between its neighbours."""
    k = int(np.argmax(nt))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, t.size - 1)]

    def neg(tt: float) -> float:
        q = np.asarray(reference.fn(tt)[0]).reshape(1, -1)
        return -float(tde_norms(model, params, mbar, q)[0])

    best_t, best = float(t[k]), float(nt[k])
    if hi > lo:
        res = optimize.minimize_scalar(neg, bounds=(lo, hi), method="bounded")
        if -res.fun > best:
            best_t, best = float(res.x), float(-res.fun)
    q = np.asarray(reference.fn(best_t)[0]).ravel()
    return Worst(best, tuple(float(x) for x in q), best_t)


def _refine_box(model, params, mbar, Qb, nb, lo, hi) -> Worst:  # type: ignore[no-untyped-def]
    """The worst box sample, refined by a bounded local search (L-BFGS-B)."""
    k = int(np.argmax(nb))
    q0, best = Qb[k], float(nb[k])

    def neg(q: np.ndarray) -> float:
        return -float(tde_norms(model, params, mbar, q.reshape(1, -1))[0])

    res = optimize.minimize(
        neg, q0, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True))
    )
    if (res.success or np.isfinite(res.fun)) and -res.fun > best:
        q0, best = np.clip(res.x, lo, hi), float(-res.fun)
    return Worst(best, tuple(float(x) for x in q0), None)


def inverse_inertia(
    model: RobotModel,
    params: ArmParams,
    reference: Reference,
    region: Region,
) -> np.ndarray:
    """M(q)⁻¹ over the trajectory and box samples of ``region``, stacked (k, n, n).

    M does not depend on M̄, so a search over M̄ computes this once and screens each
    candidate with :func:`worst_norm`.
    """
    _, Qt = trajectory_samples(reference, region.time, region.step)
    q_max = (
        np.abs(Qt).max(axis=0)
        if region.q_max is None
        else np.broadcast_to(np.asarray(region.q_max, dtype=float), (model.n,))
    )
    Q = np.vstack([Qt, box_samples(q_max, region.samples, region.seed)])
    return np.linalg.inv(inertia_at(model, params.pack(), Q))


def worst_norm(Minv: np.ndarray, Mbar: Sequence[float]) -> float:
    """max_k ‖I − M_k⁻¹ diag(M̄)‖₂ over stacked inverses (no refinement)."""
    return float(_norms(Minv, np.asarray(Mbar, dtype=float)).max())


def norm_range(Minv: np.ndarray, Mbar: Sequence[float]) -> tuple[float, float]:
    """(min, max) of ‖I − M_k⁻¹ diag(M̄)‖₂ over stacked inverses (no refinement)."""
    norms = _norms(Minv, np.asarray(Mbar, dtype=float))
    return float(norms.min()), float(norms.max())


def scale_range(Minv: np.ndarray, Mbar: np.ndarray) -> tuple[float, float] | None:
    """The interval (0, s_max) of factors s for which s·M̄ passes on the samples.

    f(s) = max_k ‖I − s M_k⁻¹ M̄‖₂ is convex with f(0) = 1, so f < 1 on (0, s*] as soon as
    f(s*) < 1 at its minimiser s*; the upper end solves f(s) = 1 beyond s*. f(s) ≥
    s ‖M_k⁻¹M̄‖ − 1 bounds the search by s < 2 / max_k ‖M_k⁻¹M̄‖.
    """
    A = Minv * Mbar[None, None, :]
    s_cap = 2.0 / float(np.linalg.norm(A, ord=2, axis=(1, 2)).max())

    def f(s: float) -> float:
        return float(_norms(Minv, s * Mbar).max())

    res = optimize.minimize_scalar(f, bounds=(0.0, s_cap), method="bounded",
                                   options={"xatol": 1e-10 * s_cap})  # fmt: skip
    s_star = float(res.x)
    if f(s_star) >= 1.0 - MARGIN_TOL:
        return None
    b = 1.01 * s_cap  # f(s_cap) >= 1 holds exactly; 1 % more keeps rounding out of it
    while f(b) < 1.0:
        b *= 2.0
    s_hi = float(optimize.brentq(lambda s: f(s) - 1.0, s_star, b, xtol=1e-12 * s_cap))
    return 0.0, s_hi


def best_diagonal_solve(
    Minv: np.ndarray, solver: str = "CLARABEL", start: int = 40
) -> tuple[np.ndarray, str]:
    """The positive diagonal M̄ minimising max_k ‖I − M_k⁻¹ M̄‖₂, and the solver status
    of its last round (``"optimal"`` or ``"optimal_inaccurate"``).

    Solved by cutting planes: the program over ``start`` evenly spread configurations,
    then again with the 20 worst configurations of the whole set added, until no sample
    exceeds the program's optimum by more than 1e-6 (at most 8 rounds). A round the
    solver calls inaccurate is solved again with the columns of M⁻¹ scaled to a unit
    mean diagonal (M̄ = S D', the same program in D'); an inaccurate status that remains
    is returned, for the report to say so. cvxpy's warning about it is not printed: the
    status says it, and the norm of the M̄ returned is evaluated in numpy either way.
    """
    k, n, _ = Minv.shape
    active = set(np.linspace(0, k - 1, min(k, start)).round().astype(int).tolist())
    scale = 1.0 / np.mean(np.abs(Minv[:, range(n), range(n)]), axis=0)
    best, status = None, ""
    for _ in range(8):
        rows = sorted(active)
        d, t, status = _min_worst(Minv, rows, solver, np.ones(n))
        if status != "optimal":
            d2, t2, status2 = _min_worst(Minv, rows, solver, scale)
            if status2 == "optimal" or d is None:
                d, t, status = d2, t2, status2
        if d is None:
            raise ParameterError(f"Lemma 2: the M̄ optimisation failed ({status})")
        best = np.maximum(d, 1e-12)
        norms = _norms(Minv, best)
        if norms.max() <= t + 1e-6:
            break
        worst = [int(j) for j in np.argsort(norms)[::-1][:20] if int(j) not in active]
        if not worst:
            break
        active.update(worst)
    return best, status  # type: ignore[return-value]


def _min_worst(
    Minv: np.ndarray, rows: list[int], solver: str, scale: np.ndarray
) -> tuple[np.ndarray | None, float, str]:
    """min t subject to ‖I − M_j⁻¹ S D'‖₂ <= t over ``rows``, in D' (M̄ = S D'): M̄, t,
    and the status."""
    import warnings

    import cvxpy as cp

    n = Minv.shape[1]
    d = cp.Variable(n, pos=True)
    t = cp.Variable()
    eye = np.eye(n)
    cons = [cp.sigma_max(eye - (Minv[j] * scale[None, :]) @ cp.diag(d)) <= t for j in rows]
    prob = cp.Problem(cp.Minimize(t), cons)
    try:
        with warnings.catch_warnings():  # the status is returned and reported instead
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        return None, math.inf, f"failed ({exc})"
    if d.value is None or t.value is None:
        return None, math.inf, str(prob.status)
    return np.asarray(d.value, dtype=float) * scale, float(t.value), str(prob.status)

