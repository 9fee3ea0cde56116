"""``design_gains``: observer gains that satisfy Lemma 1 with chosen margins.

For a given T the design is convex in (P, Y1 = P1 L1, Y2 = P2 L2, σ̃) (programs.py):

1. L1, L2 with ``objective="R"``: minimise R over (P, Y, σ̃) jointly, so L is whatever
   makes the smallest R; with ``objective="decay"``: maximise Λ subject to P ⪯ I (the
   guaranteed decay rate Λ / λmax(P) of V1), then keep that L.
2. k1 (``solve_for="k1"``): R depends on k1 through w(k1) = k1 k2 + k1^γ k3, and
   min R(k1) = min_P [2 w(k1) ‖p2‖ + 2 ‖χ ∘ p2‖] is concave in k1 (a minimum of functions
   affine in w, with w concave and increasing), so h(k1) = k1 − R(k1) is convex, h(0) < 0,
   and {k1 : h(k1) >= η_min} is a half-line [k1*, ∞) or empty. It is empty exactly when
   h's slope at infinity, 1 − 2 k2 min‖p2‖, is <= 0. Otherwise k1* is found by Newton's
   method from the right: the tangent of a convex function lies below it, so every iterate
   stays feasible, and the derivative is h' = 1 − 2 w'(k1) ‖p2*(k1)‖ (envelope theorem).
3. χ (``solve_for="chi"``, k1 fixed): χ = c I gives R = 2 (w + c) min‖p2‖ exactly, so the
   largest c with k1 − R >= η_min is (k1 − η_min) / (2 min‖p2‖) − w.

Margins: ``decay_min`` = α in Q + α P ⪯ 0 (the decay rate of V1 = e_xᵀ P e_x, and a lower
bound of condition 4's margin), ``l1_margin`` in l1_i >= t_i + margin, ``eta_min`` in
k1 − R >= η_min. Optionally a grid of scales of T is searched.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from symtdc import _validate as v
from symtdc import defaults
from symtdc._outputs import plain, record
from symtdc.controllers.observer import ObserverGains
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.lmi._data import LemmaData, check_lipschitz, switching_weight
from symtdc.lmi.certificate import Certificate, Verification, verify
from symtdc.lmi.check import SIGMA_REL, check_lemma1
from symtdc.lmi.errors import SolverError
from symtdc.lmi.programs import LemmaProgram, MaxMargin, MinR, Solution, sigma_for
from symtdc.lmi.report import Lemma1Report
from symtdc.lmi.sampling import Sampling, sample_matrix, spectral_radius
from symtdc.lmi.solvers import DEFAULT_SOLVER, check_solver
from symtdc.options import option

Objective = Literal["R", "decay"]
OBJECTIVES: tuple[str, ...] = ("R", "decay")
SolveFor = Literal["k1", "chi"]
SOLVE_FOR: tuple[str, ...] = ("k1", "chi")
#: substeps tried, in order, when the design is not told how many
SUBSTEPS: tuple[int, ...] = (1, 2, 4, 8, 16)
#: the two-step fallback bounds dt (l1 - t) by this (explicit Euler is unstable from 2 on)
TWO_STEP_DL = 1.5
#: scales of the smallest admissible t searched when no T is given (docs/lmi.md §13)
T_SEARCH: tuple[float, ...] = (1.5, 2.0, 4.0, 8.0, 16.0)


@dataclass(frozen=True)
class DesignSpec:
    """What the design must achieve.

    Parameters
    ----------
    lipschitz
        C̄ >= 0.
    eta_min
        η = k1 − R >= eta_min > 0 (rad/s).
    decay_min
        α >= 0 with Q + α P ⪯ 0 (1/s).
    l1_margin
        l1_i >= t_i + l1_margin, >= 0 (1/s).
    l1_max, l2_min, l2_max
        Bounds on L1 and L2 (keep the gains usable at the sample time).
    objective
        ``"R"`` (minimise R) or ``"decay"`` (maximise the decay rate).
    solve_for
        ``"k1"`` (smallest k1) or ``"chi"`` (largest uniform χ for the given k1).
    k1_max
        Largest acceptable k1 (rad/s).
    h
        Sample time of the observer that will run (s): adds the sampled-data condition 5
        on the same P; ``None`` designs for the paper's four conditions only.
    substeps
        Explicit Euler substeps per sample; ``None`` tries :data:`SUBSTEPS` in order and
        keeps the first that admits gains.
    sampled_decay_min
        Condition 5 with V(e⁺) <= (1 − dt · rate) V(e) per substep, rate =
        min(sampled_decay_min, (min t − C̄) / 2) (1/s; V decays at most at 2 (min t − C̄)).
    """

    lipschitz: float = 0.0
    eta_min: float = option(1e-3, type=float, help="k1 - R >= ETA_MIN (rad/s)")
    decay_min: float = option(0.0, type=float, help="Q + DECAY_MIN P <= 0 (1/s)")
    l1_margin: float = option(0.0, type=float, help="l1_i >= t_i + L1_MARGIN")
    l1_max: float = option(1e4, type=float, help="l1_i <= L1_MAX")
    l2_min: float = option(1e-3, type=float, help="l2_i >= L2_MIN")
    l2_max: float = option(1e4, type=float, help="l2_i <= L2_MAX")
    objective: Objective = option("R", choices=OBJECTIVES, help="minimise R or maximise the decay")
    solve_for: SolveFor = option("k1", choices=SOLVE_FOR, help="the smallest k1 or the largest chi")
    k1_max: float = option(1e6, type=float, help="largest acceptable k1")
    h: float | None = defaults.H
    substeps: int | None = None
    sampled_decay_min: float = option(
        0.1, type=float, help="condition 5 with V(e+) <= (1 - dt rate) V(e) per substep, "
        "rate = min(SAMPLED_DECAY_MIN, (min t - Cbar)/2) (1/s)",
    )  # fmt: skip

    def __post_init__(self) -> None:
        object.__setattr__(self, "lipschitz", check_lipschitz(self.lipschitz))
        if self.h is not None:
            object.__setattr__(self, "h", v.scalar("h", self.h, sign="positive"))
        if self.substeps is not None:
            object.__setattr__(self, "substeps", v.positive_int("substeps", self.substeps))
        for name, sign in (
            ("sampled_decay_min", "nonnegative"),
            ("eta_min", "positive"), ("decay_min", "nonnegative"), ("l1_margin", "nonnegative"),
            ("l1_max", "positive"), ("l2_min", "positive"), ("l2_max", "positive"),
            ("k1_max", "positive"),
        ):  # fmt: skip
            object.__setattr__(self, name, v.scalar(name, getattr(self, name), sign=sign))
        if self.l2_min > self.l2_max:
            raise ParameterError(
                f"l2_min: must be <= l2_max, got l2_min = {self.l2_min}, l2_max = {self.l2_max}"
            )
        for name, allowed in (("objective", OBJECTIVES), ("solve_for", SOLVE_FOR)):
            if getattr(self, name) not in allowed:
                raise UnknownNameError(
                    f"{name}: unknown {getattr(self, name)!r}; expected one of {list(allowed)}"
                )

    #: Plain-JSON view
    as_dict = record


@dataclass(frozen=True)
class DesignResult:
    """Outcome of a design.

    Attributes
    ----------
    ok
        True when gains were found and the check on them holds.
    reason
        Why not, when ``ok`` is False.
    gains
        The designed observer gains (``None`` when there are none).
    certificate, verification
        The design's own certificate (with its margins) and its numpy re-verification.
    check
        :func:`~lmi.check_lemma1` run on the designed gains.
    spec
        The design requirements.
    grid
        One row per candidate T when a grid was searched.
    solves
        Number of convex solves, and their total solver time (s).
    """

    ok: bool
    reason: str
    gains: ObserverGains | None
    certificate: Certificate | None
    verification: Verification | None
    check: Lemma1Report | None
    spec: DesignSpec
    grid: tuple[dict[str, Any], ...] = ()
    solves: int = 0
    solve_time: float = 0.0
    notes: tuple[str, ...] = field(default=())
    sampling: Sampling | None = None

    def set_args(self) -> list[str]:
        """The gains as ``--set NAME=VALUES`` arguments."""
        if self.gains is None:
            return []
        out = []
        for k, val in self.gains.as_dict().items():
            vals = val if isinstance(val, list) else [val]
            out.append(f"--set {k}=" + ",".join(f"{x:.10g}" for x in vals))
        return out

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view; ``"gains"`` is ``ObserverGains.as_dict()``."""
        return plain(
            {
                "ok": self.ok,
                "reason": self.reason,
                "gains": self.gains.as_dict() if self.gains else None,
                "set_args": self.set_args(),
                "certificate": self.certificate.as_dict() if self.certificate else None,
                "verification": self.verification.as_dict() if self.verification else None,
                "check": self.check.as_dict() if self.check else None,
                "design": self.spec.as_dict(),
                "grid": list(self.grid),
                "solves": self.solves,
                "solve_time_s": self.solve_time,
                "notes": list(self.notes),
                "sampling": self.sampling.as_dict() if self.sampling else None,
            },
            finite=True,
        )

    def format(self) -> str:
        """Readable lines."""
        lines = []
        if self.grid:
            lines.append(f"{'T scale':>8} {'ok':>4} {'k1':>12} {'chi':>12} {'decay':>10}")
            for r in self.grid:
                lines.append(
                    f"{r['scale']:>8.4g} {'yes' if r['ok'] else 'no':>4} "
                    f"{_num(r.get('k1'))} {_num(r.get('chi'))} {_num(r.get('decay'), 10)}"
                )
        if not self.ok:
            lines.append(f"no gains: {self.reason}")
        if self.gains is not None:
            lines.append("designed gains:")
            lines.extend(f"  {a}" for a in self.set_args())
        if self.verification is not None:
            ver = self.verification
            lines.append(
                f"design certificate: decay rate {ver.decay_rate:.4g} 1/s, R = {ver.R:.6g}, "
                f"eta = {ver.eta:.6g}, condition 4 margin {ver.cond4_margin:.4g}"
            )
        if self.check is not None:
            lines.append("check on the designed gains:")
            lines.append(self.check.format())
        lines.append(f"{self.solves} convex solves, {1e3 * self.solve_time:.1f} ms in the solver")
        lines.extend(f"note: {n}" for n in self.notes)
        return "\n".join(lines)


def _num(x: object, w: int = 12) -> str:
    return f"{x:>{w}.4g}" if isinstance(x, float) else f"{'-':>{w}}"


class _Counter:
    def __init__(self) -> None:
        self.n = 0
        self.t = 0.0

    def add(self, sol: Any) -> Any:
        info = sol.info if isinstance(sol, Solution) else sol
        self.n += 1
        self.t += info.solve_time
        return sol


def design_gains(
    base: ObserverGains,
    spec: DesignSpec | None = None,
    *,
    T: Sequence[float] | None = None,
    T_grid: Sequence[float] | None = None,
    search_T: bool = False,
    solver: str = DEFAULT_SOLVER,
) -> DesignResult:
    """Design L1, L2 and k1 (or χ) that satisfy Lemma 1 with the margins of ``spec``, and
    the sampled-data condition 5 at ``spec.h`` (unless ``spec.h`` is ``None``).

    Parameters
    ----------
    base
        Observer gains that supply T (unless ``T`` is given), χ, k1 (for
        ``solve_for="chi"``), k2, k3 and γ.
    spec
        Margins, bounds, objective, sampling; ``DesignSpec()`` by default (C̄ = 0,
        h = 1 ms).
    T
        Diagonal of T to design for (overrides ``base.T``).
    T_grid
        Positive scales s: each candidate is T = s · T; the best feasible one is kept
        (objective ``"R"``: smallest k1, or largest χ; ``"decay"``: largest decay rate).
    search_T
        Search T = t I over t = t_min · :data:`T_SEARCH`, t_min = C̄ + k2 √n (below it
        k2 ‖1/(t − C̄)‖ >= 1 and no k1 can satisfy condition 3); ``T``, ``T_grid`` unused.
    solver
        SDP solver.

    Returns
    -------
    DesignResult
        ``ok`` False with a reason when no gains meet the requirements.
    """
    if not isinstance(base, ObserverGains):
        raise ParameterError(f"base: expected ObserverGains, got {type(base).__name__}")
    spec = spec or DesignSpec()
    solver = check_solver(solver)
    notes: list[str] = []
    if search_T:
        t_min = spec.lipschitz + base.k2 * float(np.sqrt(base.n))
        t0 = np.full(base.n, t_min)
        scales = [x for x in T_SEARCH if t_min * x + spec.l1_margin < spec.l1_max]
        if not scales:
            raise ParameterError(
                f"l1_max: the T search starts at t = {1.5 * t_min:.4g} (t_min = Cbar + k2 sqrt(n)"
                f" = {t_min:.4g}); l1_max = {spec.l1_max} leaves no room for l1 > t"
            )
    else:
        t0 = np.asarray(v.vector("T", base.T if T is None else T, n=base.n, sign="positive"))
        scales = [1.0] if T_grid is None else list(v.vector("T_grid", T_grid, sign="positive"))
    if spec.l1_max <= float(np.max(t0)) * max(scales) + spec.l1_margin:
        raise ParameterError(
            f"l1_max: must exceed max(T) + l1_margin = "
            f"{float(np.max(t0)) * max(scales) + spec.l1_margin:.4g}, got {spec.l1_max}"
        )
    k1_free = spec.solve_for == "k1"  # the gains are checked with any k1 > 0 then
    LemmaData.from_gains(base.replace(k1=max(base.k1, 1e-12)) if k1_free else base, spec.lipschitz)
    k1_top = spec.k1_max if spec.solve_for == "k1" else base.k1
    if spec.eta_min >= k1_top:  # R >= 0: k1 - R >= eta_min needs k1 > eta_min; no solve
        which = f"k1 <= k1_max = {spec.k1_max:g}" if spec.solve_for == "k1" else f"k1 = {base.k1:g}"
        reason = (
            f"the target is infeasible: no {which} gives k1 - R >= eta_min = {spec.eta_min:g}, "
            "since R >= 0 (raise k1_max or lower eta_min)"
        )
        return _fail(spec, reason)
    count = _Counter()
    subs: tuple[int | None, ...] = (None,)
    if spec.h is not None:
        subs = (spec.substeps,) if spec.substeps is not None else SUBSTEPS
    show_grid = T_grid is not None or search_T
    failures: list[str] = []
    all_failed = True
    for j, sub in enumerate(subs):
        sampling = None if sub is None or spec.h is None else Sampling(spec.h, sub)
        best, rows = _search(base, spec, t0, scales, sampling, solver, count)
        errs = [r for r in rows if r.get("solver_failure")]
        all_failed = all_failed and len(errs) == len(rows)
        if best is None and all_failed and j == len(subs) - 1:
            raise SolverError(errs[0]["reason"], solver, "failed")
        if errs:
            failures.append(f"{sub} substeps: solver failure at T scale "
                            f"{[r['scale'] for r in errs]}")  # fmt: skip
        if best is not None:
            break
    grid = tuple(rows) if show_grid else ()
    if best is None:
        reasons = "; ".join(f"T scale {r['scale']:g}: {r['reason']}" for r in rows)
        reason = reasons if show_grid else rows[0]["reason"]
        if sampling is not None:
            reason = _sampled_rules_out(base, spec, t0, scales, subs, solver, count) or reason
            reason = "; ".join([reason, *failures])
        return DesignResult(False, reason, None, None, None, None, spec, grid, count.n,
                            count.t, sampling=sampling)  # fmt: skip
    if search_T:
        notes.append(_why_T(spec, base, t0[0], rows, best))
    if sampling is not None and sampling.substeps > 1:
        fewer = [k for k in subs if k is not None and k < sampling.substeps]
        notes.append(
            f"designed for {sampling.substeps} observer substeps: run with "
            f"--observer-substeps {sampling.substeps} (condition 5 admits no gains with "
            f"{', '.join(map(str, fewer))})"
        )
    chk = check_lemma1(best.gains, spec.lipschitz, solver=solver, sampling=sampling)
    for info in chk.solves:
        count.add(info)
    ok = chk.holds
    reason = "" if ok else "the check on the designed gains fails: " + "; ".join(chk.failing)
    return DesignResult(ok, reason, best.gains, best.certificate, best.verification, chk, spec,
                        grid, count.n, count.t, (*best.notes, *notes),
                        sampling=sampling)  # fmt: skip


def _search(
    base: ObserverGains,
    spec: DesignSpec,
    t0: np.ndarray,
    scales: list[float],
    sampling: Sampling | None,
    solver: str,
    count: _Counter,
) -> tuple[DesignResult | None, list[dict[str, Any]]]:
    """One design per scale of T; the best by the objective (None if none is feasible)."""
    rows: list[dict[str, Any]] = []
    results: list[tuple[float, DesignResult]] = []
    key = "decay" if spec.objective == "decay" else spec.solve_for  # the largest, k1 the smallest
    for s in scales:
        failure = None
        try:
            res = _design_one(base, spec, t0 * s, solver, count, sampling)
        except SolverError as exc:
            failure = str(exc)
            res = _fail(spec, failure)
        if not res.ok and sampling is not None:
            res = _two_step(base, spec, t0 * s, solver, count, sampling) or res
            if not res.ok and failure is not None:
                rows.append({"scale": s, "T": list(t0 * s), "ok": False, "reason": failure,
                             "solver_failure": True})  # fmt: skip
                continue
        row: dict[str, Any] = {"scale": s, "T": list(t0 * s), "ok": res.ok, "reason": res.reason}
        if res.gains is not None and res.verification is not None:
            row.update(k1=res.gains.k1, chi=res.gains.chi[0], decay=res.verification.decay_rate)
            if res.ok:
                results.append((-row[key] if key == "k1" else row[key], res))
        rows.append(row)
    best = max(results, key=lambda kr: kr[0])[1] if results else None
    return best, rows


def _two_step(
    base: ObserverGains,
    spec: DesignSpec,
    t: np.ndarray,
    solver: str,
    count: _Counter,
    sampling: Sampling,
) -> DesignResult | None:
    """Fallback when one P for conditions 1-5 cannot be found: design for conditions 1-4
    with l1 <= t + TWO_STEP_DL / dt (explicit Euler needs dt (l1 - t) < 2), then accept the
    gains only if the check proves condition 5 too (with a P of its own if need be)."""
    l1_max = min(spec.l1_max, float(np.min(t)) + TWO_STEP_DL / sampling.dt)
    if l1_max <= float(np.max(t)) + spec.l1_margin:
        return None
    try:
        res = _design_one(base, replace(spec, l1_max=l1_max), t, solver, count, None)
    except SolverError:
        return None
    if not res.ok or res.gains is None:
        return None
    try:  # a probe: without the second solver's retry (check_lemma1's retry)
        chk = check_lemma1(res.gains, spec.lipschitz, solver=solver, sampling=sampling,
                           retry=False)  # fmt: skip
    except SolverError:  # condition 5 not proved: try the next T or substeps
        return None
    for info in chk.solves:
        count.add(info)
    if not chk.holds:
        return None
    note = (
        f"two-step design: one P for all five conditions was not found, so L1, L2 come from "
        f"conditions 1-4 with l1 <= t + {TWO_STEP_DL:g}/dt = {l1_max:.4g}, and the check proves "
        "condition 5 on them"
    )
    return replace(res, notes=(*res.notes, note))


def _why_T(
    spec: DesignSpec, base: ObserverGains, t_min: float, rows: list[dict[str, Any]],
    best: DesignResult,
) -> str:  # fmt: skip
    assert best.gains is not None
    crit = {
        "decay": "the largest decay rate of V1",
        "chi": "the largest chi",
        "k1": "the smallest k1 (k1 - R >= eta_min)",
    }["decay" if spec.objective == "decay" else spec.solve_for]  # as _search chooses
    ok = sum(1 for r in rows if r["ok"])
    return (
        f"T searched over t I, t = t_min x {list(T_SEARCH[: len(rows)])}, t_min = Cbar + "
        f"k2 sqrt(n) = {t_min:.4g} (below it k2 ||1/(t - Cbar)|| >= 1: no k1 satisfies "
        f"condition 3); {ok} of {len(rows)} admit gains; chosen T = {best.gains.T[0]:.4g} I: "
        f"{crit}"
    )


def _sampled_rules_out(
    base: ObserverGains,
    spec: DesignSpec,
    t0: np.ndarray,
    scales: list[float],
    subs: tuple[int | None, ...],
    solver: str,
    count: _Counter,
) -> str:
    """When only the sampled-data condition rules gains out, say so with numbers."""
    best, rows = _search(base, replace(spec, h=None), t0, scales, None, solver, count)
    if best is None or best.gains is None:
        why = "; ".join(f"T = {r['T'][0]:.4g}: {r['reason']}" for r in rows)
        return f"conditions 1-4 alone admit no gains within the bounds ({why})"
    g = best.gains
    A = LemmaData.from_gains(g, spec.lipschitz).A()
    last = subs[-1] or 1
    rho = spectral_radius(sample_matrix(A, Sampling(spec.h, last)))
    dl = spec.h / last * (np.asarray(g.L1) - np.asarray(g.T))
    return (
        f"the sampled-data condition (h = {spec.h:g} s, substeps {list(subs)}) rules the gains "
        f"out: conditions 1-4 alone give T = {g.T[0]:.4g}, L1 = {max(g.L1):.4g} "
        f"(dt (l1 - t) = {dl.max():.3g} with {last} substeps, rho = {rho:.4g}), and no L1, L2 "
        f"with a P that proves both exist; lower h, raise the substeps, or lower Cbar"
    )


def _fail(spec: DesignSpec, reason: str) -> DesignResult:
    return DesignResult(False, reason, None, None, None, None, spec)


def _design_one(
    base: ObserverGains,
    spec: DesignSpec,
    t: np.ndarray,
    solver: str,
    count: _Counter,
    sampling: Sampling | None = None,
) -> DesignResult:
    C = spec.lipschitz
    if np.any(t <= C):
        i = int(np.argmin(t))
        return _fail(spec, f"t_{i + 1} = {t[i]:.4g} <= Cbar = {C:.4g}: condition 4 cannot hold "
                     "for any P2, sigma (AM-GM); raise T")  # fmt: skip
    # V's decay rate is at most 2 (min t - Cbar) (the x2 entries); ask for a quarter of it
    rate = min(spec.sampled_decay_min, 0.5 * float(np.min(t) - C))
    sampled = None if sampling is None else (sampling, rate)
    dprog = LemmaProgram(t, C, bounds=spec, decay=spec.decay_min, sampled=sampled)
    notes: list[str] = []
    if spec.objective == "decay":
        mm = count.add(MaxMargin(dprog, "box").solve(solver))
        if mm.value <= 0:
            return _fail(spec, f"no L1, L2 within the bounds give Q + {spec.decay_min:g} P < 0 "
                         f"(best margin {mm.value:.3e})")  # fmt: skip
        l1, l2 = _gains_of(dprog, mm, t, spec)
        prog = LemmaProgram(t, C, l1=l1, l2=l2, decay=spec.decay_min)
        notes.append(f"L1, L2 maximise Lambda / lambda_max(P) (= {mm.value:.4g} with P <= I)")
    else:
        prog = dprog
    # min ||p2|| over the certificates: the slope of R in k1 at infinity, and chi's budget
    sol0 = count.add(MinR(prog, np.zeros(t.size)).solve(0.5, solver, retry=False))
    if not isinstance(sol0, Solution):
        return _fail(spec, f"no L1, L2 within the bounds (l1 <= {spec.l1_max:g}, l2 <= "
                     f"{spec.l2_max:g}) satisfy Q + {spec.decay_min:g} P <= -I (condition 1 "
                     "infeasible at this T)")  # fmt: skip
    a_min = sol0.value
    if spec.solve_for == "chi":
        w = switching_weight(base.k1, base.k2, base.k3, base.gamma)
        c = (base.k1 - spec.eta_min * (1 + 1e-4)) / (2 * a_min) - w
        if c <= 0:
            short = base.k1 - 2 * w * a_min
            return _fail(spec, f"with k1 = {base.k1:.4g} no chi > 0 works: k1 - 2 w min||p2|| "
                         f"= {short:.4g} < eta_min = {spec.eta_min:.4g}")  # fmt: skip
        chi = np.full(t.size, c * (1 - 1e-6))
        sol = count.add(MinR(prog, chi).solve(w, solver, retry=False))
        k1 = base.k1
    else:
        slope = 1 - 2 * base.k2 * a_min
        if slope <= 1e-9:
            return _fail(spec, f"no k1 works: R grows like 2 k2 min||p2|| k1 = "
                         f"{2 * base.k2 * a_min:.4g} k1 >= k1; lower k2 below "
                         f"{1 / (2 * a_min):.4g} or raise T")  # fmt: skip
        chi = np.asarray(base.chi, dtype=float)
        found = _smallest_k1(MinR(prog, chi), base, spec, solver, count)
        if isinstance(found, str):
            return _fail(spec, found)
        k1, sol = found
    l1, l2 = _gains_of(prog, sol, t, spec)
    gains = base.replace(T=tuple(t), L1=tuple(l1), L2=tuple(l2), k1=float(k1), chi=tuple(chi))
    p = np.r_[sol.p1, sol.p2]
    cert = Certificate(
        tuple(sol.p1), tuple(sol.p2), sigma_for(C, sol.s, p, SIGMA_REL),
        claimed_R=sol.value / (1 - SIGMA_REL), source=f"{solver}: design",
    )  # fmt: skip
    data = LemmaData.from_gains(gains, C)
    ver = verify(data, cert)
    tol = 1e-6
    short = []
    if not ver.holds["1"] or ver.decay_rate < spec.decay_min * (1 - tol):
        short.append(f"decay rate {ver.decay_rate:.4g} < {spec.decay_min:g}")
    if ver.eta is None or ver.eta < spec.eta_min * (1 - tol):
        short.append(f"eta {ver.eta} < {spec.eta_min:g}")
    if short:
        return _fail(spec, "the design certificate does not verify in numpy: " + ", ".join(short))
    return DesignResult(True, "", gains, cert, ver, None, spec, notes=tuple(notes))


def _gains_of(
    prog: LemmaProgram, sol: Solution, t: np.ndarray, spec: DesignSpec
) -> tuple[np.ndarray, np.ndarray]:
    if prog.design:
        assert sol.y1 is not None and sol.y2 is not None
        l1 = np.clip(sol.y1 / sol.p1, t + spec.l1_margin, spec.l1_max)
        l2 = np.clip(sol.y2 / sol.p2, spec.l2_min, spec.l2_max)
        return l1, l2
    assert prog.l1 is not None and prog.l2 is not None
    return prog.l1, prog.l2


def _smallest_k1(
    mr: MinR, base: ObserverGains, spec: DesignSpec, solver: str, count: _Counter
) -> tuple[float, Solution] | str:
    """Smallest k1 with k1 − R(k1) >= η_min, by Newton's method from the right."""
    k2, k3, g = base.k2, base.k3, base.gamma
    target = spec.eta_min * (1 + 1e-4)

    def h(k: float) -> tuple[float, float, Solution]:
        sol = count.add(mr.solve(switching_weight(k, k2, k3, g), solver, retry=False))
        if not isinstance(sol, Solution):  # pragma: no cover - feasibility does not depend on k1
            raise RuntimeError("min R became infeasible while searching k1")
        dw = k2 + g * k ** (g - 1) * k3
        return k - sol.value, 1 - 2 * dw * float(np.linalg.norm(sol.p2)), sol

    k = max(base.k1, spec.eta_min, 1e-6)
    none = f"no k1 <= k1_max = {spec.k1_max:g} gives k1 - R >= eta_min = {spec.eta_min:g}"
    if spec.eta_min >= spec.k1_max:  # R >= 0, so k1 - R >= eta_min needs k1 >= eta_min
        return f"{none}: R >= 0, so k1 would have to exceed eta_min"
    k = min(k, spec.k1_max)
    hk, dk, sol = h(k)
    while hk < target:
        if k >= spec.k1_max:  # k1 - R(k1) is convex: below target up to k1_max, none works
            return none
        k = min(4 * k, spec.k1_max)
        hk, dk, sol = h(k)
    for _ in range(60):
        if hk - target <= 1e-7 * max(k, target) or dk <= 0:
            break
        k_new = max(k - (hk - target) / dk, 0.0)
        if k_new <= 0:
            break
        hn, dn, sn = h(k_new)
        if hn >= target:
            k, hk, dk, sol = k_new, hn, dn, sn
            continue
        lo, hi = k_new, k  # numerical trouble: bisect the last step
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            hm, dm, sm = h(mid)
            if hm >= target:
                hi, k, hk, dk, sol = mid, mid, hm, dm, sm
            else:
                lo = mid
            if hi - lo <= 1e-7 * hi:
                break
        break
    return k, sol
