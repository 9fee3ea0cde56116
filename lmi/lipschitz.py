"""The Lipschitz bound C̄ of Lemma 1 for the observer's F variants.

Lemma 1 needs ‖F(x1, x̂2) − F(x1, x2)‖ <= C̄ ‖x̂2 − x2‖ with x1 = q held: a Lipschitz
constant of F in x2 alone. With q̇̂ = x̂2 + T q, ∂F/∂x̂2 = ∂F/∂q̇̂, so over a box of (q, q̇̂)
that is convex in q̇̂, the mean value theorem gives C̄ = sup ‖∂F/∂q̇̂‖₂ over the box.

``paper`` and ``tde``
    F = q̈_{t−L} and F = q̈_{t−L} + M̄⁻¹ (τ − τ_{t−L}) do not depend on x̂2: C̄ = 0.
``model``
    F = M(q)⁻¹ (τ − C(q, q̇̂) q̇̂ − G(q) − f(q̇̂)) with nominal parameters. Its Jacobian
    −M⁻¹ ∂(C q̇̂ + f)/∂q̇̂ comes from CasADi and does not depend on τ or G. Two numbers:

    - a dense sampled supremum of ‖J‖₂ (random points, the box's corners, and every box
      centre the bound below visits): a lower bound of the true supremum;
    - a guaranteed upper bound by interval arithmetic on the Jacobian's SX algorithm with
      branch and bound over the box (‖J‖₂ <= ‖ |J| ‖₂ <= ‖ mag J ‖₂ entrywise, and the
      spectral norm is monotone on nonnegative matrices), where that converges within a
      budget of boxes.

With ``sign`` friction, F jumps by up to ‖M⁻¹‖ ‖2 Fc‖ where a component of q̇̂ crosses 0:
there F is not Lipschitz at all. The Jacobian (zero derivative of sign) covers the smooth
part only; the report states the size of the jump.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from symtdc import _validate as v
from symtdc._outputs import record
from symtdc.controllers.observer import F_VARIANTS
from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.lmi.interval import IntervalFunction, IntervalUnsupportedError
from symtdc.models import MODEL_NAMES, build_model
from symtdc.params import ArmParams

_NO_X2 = {
    "paper": "F = ddq_{t-L} (the delayed acceleration) does not depend on x2_hat, so "
    "F(x1, x2_hat) - F(x1, x2) = 0 for every estimation error: Cbar = 0",
    "tde": "F = ddq_{t-L} + Mbar^-1 (tau - tau_{t-L}) does not depend on x2_hat, so "
    "F(x1, x2_hat) - F(x1, x2) = 0 for every estimation error: Cbar = 0",
}


@dataclass(frozen=True)
class LipschitzReport:
    """C̄ for one F variant over one box.

    Attributes
    ----------
    F, n, model, friction
        What was bounded.
    q_max, dq_max
        The box |q_i| <= q_max_i, |q̇̂_i| <= dq_max_i.
    sampled_sup
        Largest ‖∂F/∂x̂2‖₂ found by sampling (a lower bound of the supremum).
    argmax
        Where it was found (``{"q": [...], "dq": [...]}``), or ``None``.
    guaranteed
        A proven upper bound, or ``None`` where none was obtained.
    guaranteed_method
        How it was obtained, or why there is none.
    used, used_kind
        The value a check uses: ``guaranteed`` when available, else ``sampled``.
    reason
        Why C̄ = 0 for variants that do not depend on x̂2.
    discontinuity
        Size of the jump of F at q̇̂_i = 0 with sign friction (0 when F is continuous).
    samples, boxes
        Points sampled; boxes the bound evaluated.
    """

    F: str
    n: int
    model: str | None
    friction: str | None
    q_max: tuple[float, ...]
    dq_max: tuple[float, ...]
    sampled_sup: float
    argmax: dict[str, list[float]] | None
    guaranteed: float | None
    guaranteed_method: str
    reason: str = ""
    discontinuity: float = 0.0
    samples: int = 0
    boxes: int = 0
    notes: tuple[str, ...] = field(default=())

    @property
    def used(self) -> float:
        """The C̄ a check uses: the guaranteed bound if there is one, else the sampled sup."""
        return self.guaranteed if self.guaranteed is not None else self.sampled_sup

    @property
    def used_kind(self) -> str:
        """``"guaranteed"`` or ``"sampled"``."""
        return "guaranteed" if self.guaranteed is not None else "sampled"

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view: the fields, the box as one entry, and ``used``, ``used_kind``."""
        d = record(self) | {"used": self.used, "used_kind": self.used_kind}
        d["box"] = {"q_max": d.pop("q_max"), "dq_max": d.pop("dq_max")}
        first = ("F", "n", "model", "friction", "box", "sampled_sup", "argmax", "guaranteed")
        # these keys first, then the rest of d in field order (a repeated key keeps its place)
        return {k: d[k] for k in (*first, "guaranteed_method", "used", "used_kind", *d)}

    def format(self) -> str:
        """Readable lines."""
        head = f"F = {self.F}, n = {self.n}"
        if self.model:
            head += f", model {self.model} ({self.friction} friction)"
        lines = [head]
        if self.reason:
            lines.append(f"  {self.reason}")
        else:
            lines.append(
                f"  box: |q_i| <= {_f(self.q_max)} rad, |dq_hat_i| <= {_f(self.dq_max)} rad/s"
            )
            lines.append(
                f"  sampled sup ||dF/dx2||_2 = {self.sampled_sup:.6g} ({self.samples} points)"
            )
            g = "none" if self.guaranteed is None else f"{self.guaranteed:.6g}"
            lines.append(f"  guaranteed upper bound = {g} ({self.guaranteed_method})")
        lines.append(f"  Cbar used by a check: {self.used:.6g} ({self.used_kind})")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def _f(x: tuple[float, ...]) -> str:
    return ", ".join(f"{a:.4g}" for a in x) if len(set(x)) > 1 else f"{x[0]:.4g}"


def _per_joint(name: str, value: float | Sequence[float], n: int) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(v.vector(name, value), dtype=float))
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise DimensionError(f"{name}: expected 1 or {n} values, got {arr.size}")
    if np.any(arr <= 0):
        raise ParameterError(f"{name}: must be > 0, got {arr.tolist()}")
    return tuple(float(x) for x in arr)


def jacobian_function(
    model: str, n: int, params: ArmParams, friction: str = "sign", friction_velocity: float = 1e-3
) -> ca.Function:
    """SX Function ``J(q, dq) = ∂F/∂x̂2`` of F = ``model`` with parameters ``params``."""
    mdl = build_model(model, n, friction=friction, friction_velocity=friction_velocity)  # type: ignore[arg-type]
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    F = mdl.fd(q, dq, ca.DM.zeros(n), ca.DM(params.pack()))
    return ca.Function("dF_dx2", [q, dq], [ca.densify(ca.jacobian(F, dq))], ["q", "dq"], ["J"])


def _norms(J: ca.Function, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """‖J‖₂ at the columns of q, dq (n × m)."""
    n, m = q.shape
    out = np.empty(m)
    for a in range(0, m, 4096):
        b = min(m, a + 4096)
        arr = np.asarray(J.map(b - a)(q[:, a:b], dq[:, a:b]).full())
        mats = arr.reshape(n, b - a, n).transpose(1, 0, 2)
        out[a:b] = np.linalg.norm(mats, ord=2, axis=(1, 2))
    return out


def lipschitz_bound(
    F: str,
    n: int = 2,
    *,
    model: str = "printed",
    q_max: float | Sequence[float] = math.pi,
    dq_max: float | Sequence[float] = 2 * math.pi,
    samples: int = 20_000,
    seed: int = 0,
    guaranteed: bool = True,
    rtol: float = 0.02,
    max_boxes: int = 200_000,
    friction: str = "sign",
    friction_velocity: float = 1e-3,
    params: ArmParams | None = None,
) -> LipschitzReport:
    """Estimate C̄ for an F variant of the observer over a box of (q, q̇̂).

    Parameters
    ----------
    F
        ``"paper"``, ``"tde"`` or ``"model"`` (:class:`~symtdc.controllers.ObserverOptions`).
    n
        Number of joints.
    model
        Model inside F = ``model``: ``"printed"`` (n = 2) or ``"lagrange"``.
    q_max, dq_max
        Box half-widths, one value for all joints or one per joint (rad, rad/s).
    samples
        Random points for the sampled supremum, >= 1.
    seed
        Seed of the sampling.
    guaranteed
        Also compute the interval-arithmetic upper bound.
    rtol
        The bound stops once it is within (1 + rtol) of the sampled supremum.
    max_boxes
        Budget of boxes for the bound; when it runs out the bound is what it reached.
    friction, friction_velocity
        Friction law of the model inside F (the observer uses ``sign``).
    params
        Nominal parameters; ``ArmParams.default(n)`` as the observer uses.

    Returns
    -------
    LipschitzReport

    Raises
    ------
    UnknownNameError, ParameterError, DimensionError
        Bad input, before any evaluation.
    """
    if F not in F_VARIANTS:
        raise UnknownNameError(f"F: unknown variant {F!r}; expected one of {list(F_VARIANTS)}")
    n = v.positive_int("n", n)
    qm = _per_joint("q_max", q_max, n)
    dqm = _per_joint("dq_max", dq_max, n)
    samples = v.positive_int("samples", samples)
    max_boxes = v.positive_int("max_boxes", max_boxes)
    rtol = v.scalar("rtol", rtol, sign="positive")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed: expected an integer >= 0, got {seed!r}")
    if F in _NO_X2:
        return LipschitzReport(
            F=F, n=n, model=None, friction=None, q_max=qm, dq_max=dqm, sampled_sup=0.0,
            argmax=None, guaranteed=0.0, guaranteed_method="exact: F does not depend on x2",
            reason=_NO_X2[F],
        )  # fmt: skip
    if model not in MODEL_NAMES:
        raise UnknownNameError(f"model: unknown {model!r}; expected one of {list(MODEL_NAMES)}")
    if friction not in ("sign", "tanh"):
        raise UnknownNameError(f"friction: unknown {friction!r}; expected 'sign' or 'tanh'")
    params = params or ArmParams.default(n)
    if params.n != n:
        raise DimensionError(f"params: for {params.n} joints, expected {n}")
    J = jacobian_function(model, n, params, friction, friction_velocity)
    lo0 = -np.r_[qm, dqm]
    hi0 = np.r_[qm, dqm]
    rng = np.random.default_rng(seed)
    pts = rng.uniform(lo0, hi0, (samples, 2 * n)).T
    if 2 * n <= 12:
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * (2 * n), indexing="ij")).reshape(2 * n, -1)
        pts = np.c_[pts, corners * hi0[:, None]]
    norms = _norms(J, pts[:n], pts[n:])
    k = int(np.argmax(norms))
    best, arg = float(norms[k]), pts[:, k]
    notes: list[str] = []
    g_val: float | None = None
    method = "not requested"
    boxes = 0
    if guaranteed:
        try:
            g_val, boxes, conv, c_best, c_arg = _branch_and_bound(
                J, lo0, hi0, best, rtol, max_boxes
            )
            if c_best > best:
                best, arg = c_best, c_arg
            method = f"interval arithmetic, branch and bound over {boxes} boxes" + (
                "" if conv else f" (budget of {max_boxes} boxes reached before 1 + rtol)"
            )
            if not math.isfinite(g_val):
                method = (
                    f"interval arithmetic gave no finite bound within {boxes} boxes (budget "
                    f"{max_boxes}; raise it for a finite bound)"
                )
                g_val = None
        except IntervalUnsupportedError as exc:
            method = f"unavailable: {exc}"
    jump = 0.0
    fc = np.asarray(params.Fc)
    if friction == "sign" and np.any(fc > 0):
        from symtdc.lemma2 import inertia_at  # loads scipy: only here

        mdl = build_model(model, n)
        Ms = inertia_at(mdl, params.pack(), pts[:n, :2000].T)  # M(q) at the first 2000 points
        minv = np.linalg.norm(np.linalg.inv(Ms), ord=2, axis=(1, 2))
        jump = float(minv.max() * np.linalg.norm(2 * fc))
        notes.append(
            f"sign friction: F jumps by up to ~{jump:.3g} rad/s^2 where a component of "
            "dq_hat crosses 0, so F is not Lipschitz there; Cbar bounds the smooth part only"
        )
    return LipschitzReport(
        F=F,
        n=n,
        model=model,
        friction=friction,
        q_max=qm,
        dq_max=dqm,
        sampled_sup=best,
        argmax={"q": arg[:n].tolist(), "dq": arg[n:].tolist()},
        guaranteed=g_val,
        guaranteed_method=method,
        discontinuity=jump,
        samples=int(pts.shape[1]),
        boxes=boxes,
        notes=tuple(notes),
    )


def _box_bounds(IJ: IntervalFunction, lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """Upper bounds of ‖J‖₂ over boxes (rows of lo, hi: (m, 2n))."""
    ((jl, jh),) = IJ([(lo[:, :n].T, hi[:, :n].T), (lo[:, n:].T, hi[:, n:].T)])
    mag = np.maximum(np.abs(jl), np.abs(jh))  # (n*n, m), column-major entries of J
    bad = ~np.all(np.isfinite(mag), axis=0)
    mag = np.where(np.isfinite(mag), mag, 0.0)
    mats = mag.T.reshape(-1, n, n).transpose(0, 2, 1)
    ub = np.linalg.norm(mats, ord=2, axis=(1, 2))
    ub[bad] = np.inf
    return ub


def _branch_and_bound(
    J: ca.Function, lo0: np.ndarray, hi0: np.ndarray, lb: float, rtol: float, max_boxes: int
) -> tuple[float, int, bool, float, np.ndarray]:
    """Upper bound of sup ‖J‖₂ over the box; also the best centre value found."""
    n = lo0.size // 2
    IJ = IntervalFunction(J)
    L, H = lo0[None, :].copy(), hi0[None, :].copy()
    ub = _box_bounds(IJ, L, H, n)
    evaluated = 1
    done_max = -np.inf  # largest bound among boxes retired below the target
    best_c, best_arg = lb, (lo0 + hi0) / 2
    width0 = hi0 - lo0
    while True:
        target = best_c * (1 + rtol)
        keep = ub > target
        if np.any(~keep):
            done_max = max(done_max, float(ub[~keep].max()))
        L, H, ub = L[keep], H[keep], ub[keep]
        if ub.size == 0:
            return max(done_max, best_c), evaluated, True, best_c, best_arg
        if evaluated >= max_boxes:
            return float(max(done_max, ub.max())), evaluated, False, best_c, best_arg
        k = min(ub.size, 1024, max(1, (max_boxes - evaluated) // 2))
        idx = np.argpartition(-ub, k - 1)[:k]
        pl, ph = L[idx], H[idx]
        dim = np.argmax((ph - pl) / width0, axis=1)
        mid = 0.5 * (pl[np.arange(k), dim] + ph[np.arange(k), dim])
        l1, h1 = pl.copy(), ph.copy()
        h1[np.arange(k), dim] = mid
        l2, h2 = pl.copy(), ph.copy()
        l2[np.arange(k), dim] = mid
        cl, ch = np.r_[l1, l2], np.r_[h1, h2]
        cub = _box_bounds(IJ, cl, ch, n)
        centres = 0.5 * (cl + ch)
        cn = _norms(J, centres[:, :n].T, centres[:, n:].T)
        j = int(np.argmax(cn))
        if cn[j] > best_c:
            best_c, best_arg = float(cn[j]), centres[j]
        evaluated += 2 * k
        rest = np.ones(ub.size, dtype=bool)
        rest[idx] = False
        L, H, ub = np.r_[L[rest], cl], np.r_[H[rest], ch], np.r_[ub[rest], cub]
