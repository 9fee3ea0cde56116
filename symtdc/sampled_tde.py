"""The sampled TDE loop: Lemma 2 for the signals the controller really gets.

Lemma 2 (‖I − M⁻¹M̄‖₂ < 1) is the stability condition of the time-delay estimate when
τ_{t−L} and q̈_{t−L} are a consistent pair (docs/tde.md). A front end that reads q only
hands the estimate an acceleration that is older than the torque it is paired with: the
second difference of q is centred half a sample back, and the observer (18) propagates
F = q̈_{t−L} over the next interval before its estimate is used, one more sample. Each
sample of lag shrinks the range of M⁻¹M̄ for which the estimate is stable (docs/tde.md,
"The sampled TDE loop").

This module decides that range for the controller as it is built. With q frozen, the
plant's acceleration is a = M(q)⁻¹τ (Coriolis, gravity and friction drop out of the
linearization), and with a diagonal M̄ and gains equal on every joint the loop
decouples along the eigenvectors of X = M(q)⁻¹M̄ (real, positive: X is similar to
M^-½ M̄ M^-½). So the n-joint loop is stable iff the one-joint loop is, with the plant
a = (λ / m̄) τ, for every eigenvalue λ of X. The one-joint loop is the controller's own
CasADi step, built for n = 1 and linearized at rest (switching terms and the adaptive
gains at K̂ = 0 drop out: their derivative is 0 there), closed with the exact
zero-order-hold double integrator. States that feed nothing back (an adaptive gain at
K̂ = 0, a flag) are removed first: their eigenvalue is the adaptation's own, not the
loop's. The condition is ρ < 1 of what remains, on a grid of λ over the range the
reference visits. Gains that differ between joints break the exact decoupling; then each
distinct joint's one-joint loop is checked and the worst is reported (a reading, not a
proof: the robots' designed observer gains differ in their fourth digit at most).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from symtdc.controllers.base import Controller, Gains
from symtdc.errors import DimensionError

#: λ grid points between the smallest and largest eigenvalue on the reference
GRID = 64
#: the loop counts as stable when ρ < 1 − RADIUS_TOL (round-off of the eigenvalues)
RADIUS_TOL = 1e-9
#: z fields set to 1 at the linearization point (the loop has started)
FLAGS = ("primed", "started")


def loop_function(ctrl: Controller, p: np.ndarray) -> Any:
    """λ ↦ one-sample map of the linearized one-joint loop with plant a = (λ / m̄) τ.

    State (q, q̇, z); see the module docstring. ``ctrl`` is built for one joint; the
    result is a CasADi Function of λ.
    """
    import casadi as ca

    if ctrl.n != 1:
        raise DimensionError(f"loop_function: needs a one-joint controller, got n = {ctrl.n}")
    h = ctrl.h
    mbar = float(p[ctrl.p_layout.slice("Mbar")][0])
    lam = ca.SX.sym("lam")
    b = lam / mbar
    z = ca.SX.sym("z", ctrl.z_layout.size)
    x = ca.SX.sym("x", 2)
    ys = {"q": x[0], "dq": x[1]}
    if "ddq_prev" in ctrl.y_layout.names:  # acceleration under the last torque
        ys["ddq_prev"] = b * z[ctrl.z_layout.slice("tau_hist")][0]
    y = ca.vertcat(*[ys[name] for name in ctrl.y_layout.names])
    tau, zn = ctrl.step(z, y, ca.DM.zeros(ctrl.r_layout.size), ca.DM(p))
    xn = ca.vertcat(x[0] + h * x[1] + 0.5 * h * h * b * tau, x[1] + h * b * tau)
    state = ca.vertcat(x, z)
    A = ca.jacobian(ca.vertcat(xn, zn), state)
    rest = np.zeros(2 + ctrl.z_layout.size)  # (q, dq, z), the FLAGS set to 1
    for f in FLAGS:
        if f in ctrl.z_layout.names:
            rest[2:][ctrl.z_layout.slice(f)] = 1.0
    return ca.Function("loop_map", [lam], [ca.substitute(A, state, ca.DM(rest))])


def loop_part(A: np.ndarray) -> np.ndarray:
    """A without the states that feed no other state (module docstring)."""
    keep = list(range(A.shape[0]))
    changed = True
    while changed:
        changed = False
        for j in list(keep):
            others = [i for i in keep if i != j]
            if not np.any(A[np.ix_(others, [j])]):
                keep.remove(j)
                changed = True
    return A[np.ix_(keep, keep)]


def loop_radius(loop: Any, lam: float) -> float:
    """Spectral radius at eigenvalue λ of the loop of :func:`loop_function`."""
    A = loop_part(np.array(loop(lam)))
    return float(max(abs(np.linalg.eigvals(A)))) if A.size else 0.0


@dataclass(frozen=True)
class SampledTDEReport:
    """The sampled TDE loop condition on a reference.

    Attributes
    ----------
    lam_range
        (min, max) over the reference of the eigenvalues of M(q)⁻¹M̄.
    radius
        Largest spectral radius of the loop over the λ grid and joints.
    at_lam
        The λ where it occurs.
    lam_limit
        The largest λ ≤ 2 up to which the loop is stable from the middle of the range on
        (None when it is stable up to 2, the end of Lemma 2's range for a consistent pair).
    lam_lower
        The smallest λ from which the loop is stable up to the middle of the range (None
        when the middle itself is unstable). Below it the TDE is slower than the PD loop
        (time constant h / λ) and a slow mode grows (docs/robots.md).
    front_end
        ``"<velocity>/<measurement>"`` of the loop checked.
    """

    lam_range: tuple[float, float]
    radius: float
    at_lam: float
    lam_limit: float | None
    lam_lower: float | None
    front_end: str

    @property
    def holds(self) -> bool:
        """True when the loop is stable on the whole λ range of the reference."""
        return self.radius < 1.0 - RADIUS_TOL

    def line(self) -> str:
        """One line for reports."""
        verdict = "holds" if self.holds else "FAILS (radius >= 1)"
        top = "2" if self.lam_limit is None else f"{self.lam_limit:.4f}"
        low = "?" if self.lam_lower is None else f"{self.lam_lower:.4f}"
        lim = f"; stable for eig in ({low}, {top})"
        lo, hi = self.lam_range
        return (
            f"sampled TDE loop ({self.front_end}): eig(M^-1 Mbar) in [{lo:.4f}, {hi:.4f}], "
            f"spectral radius {self.radius:.6f} at eig {self.at_lam:.4f}{lim}: {verdict}"
        )


def eig_range(Ms: np.ndarray, Mbar: np.ndarray) -> tuple[float, float]:
    """(min, max) of the eigenvalues of M_k⁻¹ M̄ over the stacked M_k."""
    d = np.sqrt(np.asarray(Mbar, dtype=float))
    # M⁻¹ M̄ is similar to D M⁻¹ D with D = M̄^½: symmetric, so eigvalsh
    lams = [np.linalg.eigvalsh(d[:, None] * np.linalg.inv(M) * d[None, :]) for M in Ms]
    return float(min(x[0] for x in lams)), float(max(x[-1] for x in lams))


def check_loop(
    loops: list[Any],
    lam_range: tuple[float, float],
    front_end: str,
    grid: int = GRID,
) -> SampledTDEReport:
    """The condition for the loops of :func:`one_joint_loops` on ``lam_range``."""
    lo, hi = lam_range
    lams = np.linspace(lo, hi, grid) if hi > lo else np.array([lo])
    worst, at = -1.0, lo
    for loop in loops:
        for lam in np.concatenate([lams, [lo, hi]]):
            r = loop_radius(loop, float(lam))
            if r > worst:
                worst, at = r, float(lam)
    probe = 0.5 * (lo + hi)  # lo itself when hi == lo
    top = stable_limit(loops, probe)
    bottom = lower_limit(loops, probe) if _stable(loops, probe) else None
    return SampledTDEReport((lo, hi), worst, at, top, bottom, front_end)


def stable_limit(loops: list[Any], lo: float, top: float = 2.0) -> float | None:
    """Largest λ in [lo, top] such that the loop is stable on [λ_0, λ], λ_0 the first
    stable grid point at or above ``lo`` (grid of 200, then bisection on the crossing);
    None if stable up to ``top``."""
    grid = np.linspace(lo, top, 201)
    inside = False
    prev = lo
    for lam in grid:
        ok = _stable(loops, float(lam))
        if ok:
            inside = True
        elif inside:
            a, b = prev, float(lam)
            for _ in range(30):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if _stable(loops, mid) else (a, mid)
            return a
        prev = float(lam)
    return None


def lower_limit(loops: list[Any], hi: float) -> float:
    """Smallest λ such that the loop is stable on [λ, ``hi``] (bisection from 0, where
    the TDE is off and the loop is unstable); ``hi`` must be stable."""
    a, b = 0.0, hi
    for _ in range(40):
        mid = 0.5 * (a + b)
        a, b = (a, mid) if _stable(loops, mid) else (mid, b)
    return b


def _stable(loops: list[Any], lam: float) -> bool:
    return all(loop_radius(loop, lam) < 1.0 - RADIUS_TOL for loop in loops)


def one_joint_loops(name: str, gains: Gains, **build: Any) -> list[Any]:
    """Controller ``name`` built for one joint with each joint's gains (``build``: the
    options of :func:`symtdc.controllers.table.build_controller`, ``n`` excepted)."""
    from symtdc.controllers.table import build_controller, gains_class

    cls = gains_class(name, build.get("velocity"))
    distinct: list[dict[str, Any]] = []
    for j in range(gains.n):  # joint j's entries of every gain (scalars as they are)
        vals = {k: (x[j],) if isinstance(x, tuple) else x for k, x in gains.values().items()}
        if vals not in distinct:
            distinct.append(vals)
    ctrls = [build_controller(name, n=1, gains=cls.default(1).replace(**v), **build)
             for v in distinct]  # fmt: skip
    return [loop_function(ctrl, ctrl.p) for ctrl in ctrls]

