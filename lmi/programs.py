"""Lemma 1 as convex programs (cvxpy), and bounds from their duals checked in numpy.

Convex form (docs/lmi.md). All blocks of P, A and φ are diagonal, so after ordering the
states joint by joint, Q is block diagonal with one 2 × 2 block per joint, and Q < 0 is n
small LMIs that share σ. With σ̃ = C̄ σ (well scaled for every C̄ > 0) the Schur
complement of P P / σ gives, for joint i with x = (p1_i, p2_i, σ̃)::

    [[2 p1 (t − l1) + r,   p1 − p2 (t² + l2),   √C̄ p1,   0    ],
     [p1 − p2 (t² + l2),  −2 p2 t + C̄ σ̃ + r,   0,       √C̄ p2],
     [√C̄ p1,               0,                  −σ̃,      0    ],
     [0,                    √C̄ p2,              0,       −σ̃   ]]  ⪯ 0

which is Q_i + r I ⪯ 0. For C̄ = 0 the σ terms drop out (σ → ∞) and the block is 2 × 2;
a finite σ is chosen afterwards (:func:`sigma_for`). In design, Y1 = P1 L1 and
Y2 = P2 L2 replace the products: 2 p1 (t − l1) = 2 t p1 − 2 y1 and
p1 − p2 (t² + l2) = p1 − t² p2 − y2, which keeps every block linear.

``r = 1`` normalises the certificate (Λ >= 1); R is homogeneous of degree 0 in (P, σ), so
min over certificates of the numerator of (29) subject to Q ⪯ −I is min R.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import cvxpy as cp
import numpy as np

from symtdc.lmi._data import a_matrix
from symtdc.lmi.errors import SolverError
from symtdc.lmi.solvers import SolveInfo, fallback_solvers, solve

if TYPE_CHECKING:
    from symtdc.lmi.design import DesignSpec

Form = Literal["joint", "full"]
FORMS: tuple[str, ...] = ("joint", "full")


@dataclass(frozen=True)
class JointBlocks:
    """One joint's LMI: M(x) = Σ_k x_k F[k], constraint M(x) + r B ⪯ 0."""

    F: dict[str, np.ndarray]
    B: np.ndarray


def joint_blocks(
    t: float,
    C: float,
    *,
    l1: float | None = None,
    l2: float | None = None,
    decay: float = 0.0,
) -> JointBlocks:
    """Coefficient matrices of one joint's LMI (module docstring).

    With ``l1 = l2 = None`` the block is for design, with variables y1 = p1 l1 and
    y2 = p2 l2. ``decay`` adds α P, so that the constraint reads Q + α P + r I ⪯ 0.
    """
    m = 4 if C > 0 else 2
    design = l1 is None
    F: dict[str, np.ndarray] = {k: np.zeros((m, m)) for k in ("p1", "p2")}
    F["p1"][0, 0] = 2 * t + decay if design else 2 * (t - l1) + decay  # type: ignore[operator]
    F["p1"][0, 1] = F["p1"][1, 0] = 1.0
    F["p2"][0, 1] = F["p2"][1, 0] = -(t**2) if design else -(t**2 + l2)  # type: ignore[operator]
    F["p2"][1, 1] = -2 * t + decay
    if C > 0:
        rc = float(np.sqrt(C))
        F["p1"][0, 2] = F["p1"][2, 0] = rc
        F["p2"][1, 3] = F["p2"][3, 1] = rc
        F["s"] = np.diag([0.0, C, -1.0, -1.0])
    if design:
        F["y1"] = np.zeros((m, m))
        F["y1"][0, 0] = -2.0
        F["y2"] = np.zeros((m, m))
        F["y2"][0, 1] = F["y2"][1, 0] = -1.0
    B = np.zeros((m, m))
    B[0, 0] = B[1, 1] = 1.0
    return JointBlocks(F, B)


def affine(F: dict[str, np.ndarray], x: dict[str, Any], start: Any = 0) -> Any:
    """``start`` + Σ_k x_k F_k over the keys of ``F`` (terms whose x_k is None left out)."""
    return sum((x[k] * Fk for k, Fk in F.items() if x[k] is not None), start)


@dataclass(frozen=True)
class Solution:
    """Primal values (and per-joint duals of the LMIs, when available) of one solve."""

    p1: np.ndarray
    p2: np.ndarray
    s: float
    y1: np.ndarray | None
    y2: np.ndarray | None
    value: float
    info: SolveInfo
    duals: tuple[np.ndarray, ...] | None


class LemmaProgram:
    """The LMIs of condition 1 for n joints, as cvxpy constraints.

    Parameters
    ----------
    t, C
        Diagonal of T and C̄.
    l1, l2
        Diagonals of L1, L2 (check), or ``None`` for design (then ``bounds`` is needed).
    decay
        α >= 0: adds the constraint Q + α P ⪯ 0 (a decay-rate margin of V1 = e_xᵀ P e_x),
        separate from the normalisation Q + r I ⪯ 0 so that both stay homogeneous and
        min R keeps its meaning.
    bounds
        The design's bounds on L1, L2 (its :class:`~symtdc.lmi.design.DesignSpec`):
        l1_i >= t_i + l1_margin, l1_i <= l1_max, l2_min <= l2_i <= l2_max, linear in
        y1 = p1 l1 and y2 = p2 l2.
    sampled
        ``(Sampling, rate)`` (design only): adds condition 5 on the same P and Y,
        V(e⁺) <= (1 − dt rate) V(e) per substep (lmi/sampled.py).
    form
        ``"joint"``: n LMIs of size 4 (2 when C̄ = 0); ``"full"``: the one 4n × 4n LMI
        [[P A + Aᵀ P + C̄ σ̃ E + r I, √C̄ P], [√C̄ P, −σ̃ I]] ⪯ 0 as printed (check only; a
        cross-check of the decomposition).
    """

    def __init__(
        self,
        t: np.ndarray,
        C: float,
        *,
        l1: np.ndarray | None = None,
        l2: np.ndarray | None = None,
        decay: float = 0.0,
        bounds: DesignSpec | None = None,
        form: Form = "joint",
        sampled: tuple[Any, float] | None = None,
    ) -> None:
        self.t = np.asarray(t, dtype=float)
        self.n = n = self.t.size
        self.C = float(C)
        self.design = l1 is None
        if self.design and bounds is None:
            raise ValueError("design programs need bounds")  # internal misuse
        if self.design and form != "joint":
            raise ValueError("the full form is for checks only")  # internal misuse
        self.l1 = None if l1 is None else np.asarray(l1, dtype=float)
        self.l2 = None if l2 is None else np.asarray(l2, dtype=float)
        self.decay = float(decay)
        self.form = form
        self.blocks = [self._joint(i, 0.0) for i in range(n)]
        self.decay_blocks = [self._joint(i, self.decay) for i in range(n)] if decay > 0 else []
        self.p1 = cp.Variable(n, nonneg=True, name="p1")
        self.p2 = cp.Variable(n, nonneg=True, name="p2")
        self.s = cp.Variable(nonneg=True, name="sigma_tilde") if self.C > 0 else None
        self.y1 = cp.Variable(n, name="y1") if self.design else None
        self.y2 = cp.Variable(n, name="y2") if self.design else None
        self.bounds = bounds
        self.sampled = sampled

    def _joint(self, i: int, decay: float) -> JointBlocks:
        l1, l2 = (None, None) if self.design else (self.l1[i], self.l2[i])  # type: ignore[index]
        return joint_blocks(self.t[i], self.C, l1=l1, l2=l2, decay=decay)

    # -- constraints ------------------------------------------------------------------
    def x(self, i: int) -> dict[str, Any]:
        """Joint ``i``'s variables under the keys of its coefficient matrices."""
        x = {"p1": self.p1[i], "p2": self.p2[i], "s": self.s}
        if self.design:
            x.update(y1=self.y1[i], y2=self.y2[i])  # type: ignore[index]
        return x

    def lmis(self, r: float | cp.Expression) -> list[cp.Constraint]:
        """Q_i + r I ⪯ 0 for every joint (or the one full LMI), then Q_i + α P_i ⪯ 0.

        The first n constraints (one, for the full form) are the normalised ones whose
        duals the bounds use.
        """
        if self.form == "full":
            out = [self._full_lmi(r, 0.0)]
            return out + ([self._full_lmi(0.0, self.decay)] if self.decay > 0 else [])
        out = []
        for blocks, rr in ((self.blocks, r), (self.decay_blocks, 0.0)):
            out += [affine(blk.F, self.x(i), rr * blk.B) << 0 for i, blk in enumerate(blocks)]
        return out

    def _full_lmi(self, r: float | cp.Expression, decay: float) -> cp.Constraint:
        n, C = self.n, self.C
        A = a_matrix(self.t, self.l1, self.l2)  # type: ignore[arg-type]
        P = cp.diag(cp.hstack([self.p1, self.p2]))
        top = P @ A + A.T @ P + r * np.eye(2 * n) + decay * P
        if C == 0:
            return top << 0
        E = np.diag(np.r_[np.zeros(n), np.ones(n)])
        top = top + C * self.s * E
        rc = float(np.sqrt(C))
        big = cp.bmat([[top, rc * P], [rc * P, -self.s * np.eye(2 * n)]])
        return big << 0

    def design_constraints(self) -> list[cp.Constraint]:
        """Linear bounds on y1, y2, and condition 5 when asked for (design only)."""
        if not self.design:
            return []
        b = self.bounds
        assert b is not None and self.y1 is not None and self.y2 is not None
        extra: list[cp.Constraint] = []
        if self.sampled is not None:
            from symtdc.lmi.sampled import sampled_constraints

            extra = sampled_constraints(self, self.sampled[0], self.sampled[1])[0]
        return [
            *extra,
            self.y1 >= cp.multiply(self.t + b.l1_margin, self.p1),
            self.y1 <= b.l1_max * self.p1,
            self.y2 >= b.l2_min * self.p2,
            self.y2 <= b.l2_max * self.p2,
        ]

    def _solution(self, value: float, info: SolveInfo, cons: list[cp.Constraint]) -> Solution:
        duals = None
        if self.form == "joint":
            vals = [c.dual_value for c in cons[: self.n]]
            if all(d is not None for d in vals):
                duals = tuple(np.asarray(d, dtype=float) for d in vals)
        return Solution(
            p1=np.asarray(self.p1.value, dtype=float),
            p2=np.asarray(self.p2.value, dtype=float),
            s=float(self.s.value) if self.s is not None else 0.0,
            y1=None if self.y1 is None else np.asarray(self.y1.value, dtype=float),
            y2=None if self.y2 is None else np.asarray(self.y2.value, dtype=float),
            value=float(value),
            info=info,
            duals=duals,
        )


class MinR:
    """min over certificates of the numerator of (29) with Λ >= 1; value = min R: min
    2 w ‖p2‖ + 2 ‖χ ∘ p2‖ subject to Q ⪯ −I and Q + α P ⪯ 0 (w a parameter).

    The objective is ``2 w ‖p2‖ + 2 c ‖χ ∘ p2‖`` with c = 1; when a solve fails it is
    retried with the objective divided by w + max χ (w / that and c = 1 / that: the same
    minimiser, an objective of order 1 however large k1 makes w), then with a second
    solver (:func:`~symtdc.lmi.solvers.fallback_solvers`).
    """

    def __init__(self, prog: LemmaProgram, chi: np.ndarray) -> None:
        self.prog = prog
        self.w = cp.Parameter(nonneg=True, name="w")
        self.c = cp.Parameter(nonneg=True, name="c", value=1.0)
        self.chi = chi = np.asarray(chi, dtype=float)
        self.cons = prog.lmis(1.0) + prog.design_constraints()
        obj = 2 * self.w * cp.norm(prog.p2, 2) + 2 * self.c * cp.norm(cp.multiply(chi, prog.p2), 2)
        self.problem = cp.Problem(cp.Minimize(obj), self.cons)

    def solve(self, w: float, solver: str, *, retry: bool = True) -> Solution | SolveInfo:
        """A :class:`Solution`, or the :class:`SolveInfo` of an infeasible problem;
        ``retry=False`` keeps to ``solver`` (the rescaled attempt included), for the
        design's probes, where a second solver costs seconds per failed candidate.

        Raises
        ------
        SolverError
            When every attempt (class docstring) failed; the first attempt's error.
        """
        scale = float(w) + float(np.max(self.chi, initial=0.0))
        attempts = [(solver, 1.0)]
        if scale > 1.0:
            attempts.append((solver, scale))
        if retry:
            attempts += [(other, max(scale, 1.0)) for other in fallback_solvers(solver)[1:]]
        first: SolverError | None = None
        for name, sc in attempts:
            self.w.value, self.c.value = float(w) / sc, 1.0 / sc
            try:
                info = solve(self.problem, name, "min R")
            except SolverError as exc:
                first = first or exc
                continue
            if info.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
                return info
            return self.prog._solution(self.problem.value * sc, info, self.cons)
        assert first is not None
        raise first


class MaxMargin:
    """max Λ with Q + Λ I ⪯ 0 and Q + α P ⪯ 0 under a normalisation of P, tr P = 1
    (``"trace"``) or P ⪯ I (``"box"``): always feasible."""

    def __init__(self, prog: LemmaProgram, normalise: Literal["trace", "box"]) -> None:
        self.prog = prog
        self.Lam = cp.Variable(name="Lambda")
        norm = (
            [cp.sum(prog.p1) + cp.sum(prog.p2) == 1]
            if normalise == "trace"
            else [prog.p1 <= 1, prog.p2 <= 1]
        )
        self.cons = prog.lmis(self.Lam) + prog.design_constraints() + norm
        self.problem = cp.Problem(cp.Maximize(self.Lam), self.cons)

    def solve(self, solver: str) -> Solution:
        """Solve; the problem is always feasible, so anything else is a solver failure."""
        info = solve(self.problem, solver, "max margin")
        if info.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise SolverError(
                f"max margin: an always-feasible problem came back {info.status!r}",
                solver,
                info.status,
            )
        return self.prog._solution(self.problem.value, info, self.cons)


# -- dual bounds, checked in numpy ----------------------------------------------------
def _psd_part(Z: np.ndarray) -> np.ndarray:
    """Symmetric PSD part of a dual matrix (the sign convention is irrelevant)."""
    Z = 0.5 * (Z + Z.T)
    if np.trace(Z) < 0:
        Z = -Z
    lam, V = np.linalg.eigh(Z)
    return (V * np.clip(lam, 0.0, None)) @ V.T


def _coeffs(blocks: list[JointBlocks], Z: list[np.ndarray]) -> dict[str, np.ndarray]:
    """c_k = tr(Z_i F_k^i) per joint for every variable key."""
    keys = blocks[0].F.keys()
    return {
        k: np.array([np.sum(Zi * b.F[k]) for Zi, b in zip(Z, blocks, strict=True)]) for k in keys
    }


def _repair_sigma(blocks: list[JointBlocks], Z: list[np.ndarray], C: float) -> None:
    """Make Σ_i tr(Z_i F_σ̃^i) >= 0 by adding a multiple of e2 e2ᵀ (changes no c_p1)."""
    if "s" not in blocks[0].F:
        return
    c_s = float(sum(np.sum(Zi * b.F["s"]) for Zi, b in zip(Z, blocks, strict=True)))
    if c_s < 0:
        Z[0][1, 1] += -c_s / C


def dual_r_lower(
    blocks: list[JointBlocks], duals: tuple[np.ndarray, ...], w: float, chi: np.ndarray, C: float
) -> float:
    """A lower bound on min R from any PSD matrices Z_i, by weak duality (docs/lmi.md).

    For feasible x >= 0, Σ_i tr(Z_i (M_i(x) + B_i)) <= 0 gives
    Σ_i tr(Z_i B_i) <= −Σ_k c_k x_k. With c_p1 >= 0, c_σ̃ >= 0 (made so by adding PSD
    terms) and d = max(−c_p2, 0): Σ tr(Z B) <= dᵀ p2 <= N(p2) once d is in the dual ball
    of N(p) = 2 w ‖p‖ + 2 ‖χ ∘ p‖, which holds after scaling Z by
    ρ = min(1, 2 w / ‖d‖ + 2 / ‖d / χ‖).
    """
    Z = [_psd_part(z) for z in duals]
    c = _coeffs(blocks, Z)
    for i, b in enumerate(blocks):
        if c["p1"][i] < 0:
            F = b.F["p1"]
            y = 1.0 - F[0, 0] / 2.0  # v = e1 + y e2 gives vᵀ F_p1 v = F00 + 2 y = 2
            v = np.zeros(F.shape[0])
            v[0], v[1] = 1.0, y
            gain = float(v @ F @ v)
            Z[i] = Z[i] + (-c["p1"][i] / gain) * np.outer(v, v)
    _repair_sigma(blocks, Z, C)
    c = _coeffs(blocks, Z)
    d = np.maximum(-c["p2"], 0.0)
    nd = float(np.linalg.norm(d))
    rho = 1.0
    if nd > 0:
        rho = min(1.0, 2 * w / nd + 2 / float(np.linalg.norm(d / chi)))
    return rho * float(sum(np.sum(Zi * b.B) for Zi, b in zip(Z, blocks, strict=True)))


def dual_margin_upper(blocks: list[JointBlocks], duals: tuple[np.ndarray, ...], C: float) -> float:
    """An upper bound on max Λ (tr P = 1) from any PSD Z_i, by weak duality.

    With Σ_i tr(Z_i B_i) = 1 and c_σ̃ >= 0: Λ <= −Σ_k c_k x_k <= max_k (−c_k) over the
    p variables, since they sum to 1. A negative bound proves that no (P, σ) satisfies
    condition 1.
    """
    Z = [_psd_part(z) for z in duals]
    _repair_sigma(blocks, Z, C)
    tot = float(sum(np.sum(Zi * b.B) for Zi, b in zip(Z, blocks, strict=True)))
    if tot <= 0:
        return float("inf")
    Z = [Zi / tot for Zi in Z]
    c = _coeffs(blocks, Z)
    return float(max(np.max(-c["p1"]), np.max(-c["p2"])))


def sigma_for(C: float, s: float, p: np.ndarray, rel: float = 1e-9) -> float:
    """σ of the certificate: σ̃ / C̄, or for C̄ = 0 one so large that P P / σ ⪯ rel · I."""
    if C > 0:
        return s / C
    return float(np.max(p) ** 2 / rel)
