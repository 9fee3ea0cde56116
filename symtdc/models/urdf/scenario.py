"""The default scenario of a URDF robot: reference, initial state, gains, Lemma 2.

The rule (docs/robots.md, docs/choices.md):

* **Reference.** Each joint moves in a band of width A_i = min(1 rad, half its range)
  centred in its limits (centre 0 without limits):
  q_d,i(t) = q_lo,i + A_i s(t), s(t) = (1 - cos(2 pi t / T_p))^2 / 4, period T_p = 5 s.
  s(0) = s'(0) = s''(0) = 0, so the robot starts at rest on the reference
  (q(0) = q_d(0), dq(0) = 0) with no jump in the desired acceleration either.
* **M̄.** Half of D*, the diagonal that minimises the worst Lemma 2 norm
  max_k ‖I − M(q_k)⁻¹ D‖₂ over 51 samples q_k of one period (a convex program: the norm
  is convex in D; :func:`symtdc.lemma2.best_diagonal`, cvxpy with Clarabel), rounded
  to 3 significant digits. The scalar D = m I with m < 2 λ_min(M) satisfies the bound,
  so the program is feasible, and by convexity ‖I − M⁻¹ D*/2‖ ≤ 1/2 + ‖I − M⁻¹ D*‖/2 < 1
  as well. The half is margin for the observer: with D* itself (norm 0.99 on the Panda)
  the velocity-free loop, whose acceleration estimate lags one more sample, diverges on
  the Panda within 1.3 s.
  ``Robot.Mbar`` in :data:`symtdc.models.urdf.robots.ROBOTS` holds the result and a
  test recomputes it.
* **K_P, K_D.** Critically damped error dynamics (5) at ω = 10 rad/s: K_P = ω²,
  K_D = 2ω on every joint (tdc; the other TDC laws keep their defaults). For a law
  without M̄ whose K_P, K_D are torques per error (``pd-gravity``): the same ω on the
  diagonal of M(q_d(0)), K_P = ω² M_ii, K_D = 2ω M_ii.
* **Lemma 2 check.** ‖I − M⁻¹ M̄‖₂ on 401 samples of the period, min and max reported.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from symtdc.errors import ParameterError
from symtdc.models.base import RobotModel
from symtdc.reference import Reference

PERIOD = 5.0
BAND = 1.0
OMEGA = 10.0
DESIGN_SAMPLES = 51
CHECK_SAMPLES = 401


@dataclass(frozen=True)
class Scenario:
    """A robot's default closed-loop experiment.

    Attributes
    ----------
    reference
        q_d(t) as text for :meth:`symtdc.reference.Reference.parse`.
    q0
        Initial position q_d(0) (the robot starts at rest there).
    time
        Horizon (s): two periods.
    Mbar, KP, KD
        Diagonals of the TDC gains.
    Mdiag
        Diagonal of M(q0), for gains in torque units.
    lemma2
        (min, max) of ‖I − M(q)⁻¹ M̄‖₂ over the reference; Lemma 2 needs max < 1.
    """

    reference: str
    q0: tuple[float, ...]
    time: float
    Mbar: tuple[float, ...]
    KP: tuple[float, ...]
    KD: tuple[float, ...]
    lemma2: tuple[float, float]
    Mdiag: tuple[float, ...] = ()

    def gains_for(self, names: tuple[str, ...]) -> dict[str, tuple[float, ...]]:
        """The scenario's values for a gains class with these field names (docstring rule)."""
        if "Mbar" in names:
            out = {"Mbar": self.Mbar}
            if "KP" in names and "KD" in names:
                out.update(KP=self.KP, KD=self.KD)
            return out
        if "KP" in names and "KD" in names:  # torque units (N m/rad)
            return {
                "KP": tuple(OMEGA**2 * m for m in self.Mdiag),
                "KD": tuple(2 * OMEGA * m for m in self.Mdiag),
            }
        return {}

    @property
    def lemma2_holds(self) -> bool:
        """True when the worst norm on the reference is below 1."""
        return self.lemma2[1] < 1.0


def band(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower end q_lo and width A of each joint's band (module docstring)."""
    lim = model.limits
    n = model.n
    lo = np.full(n, -np.inf) if lim is None else np.asarray(lim.lower, dtype=float)
    hi = np.full(n, np.inf) if lim is None else np.asarray(lim.upper, dtype=float)
    finite = np.isfinite(lo) & np.isfinite(hi)
    centre = np.zeros(n)
    width = np.full(n, BAND)
    centre[finite] = 0.5 * (lo[finite] + hi[finite])
    width[finite] = np.minimum(BAND, 0.5 * (hi[finite] - lo[finite]))

    # 6 significant digits, the same numbers in the reference text and the samples
    def r6(x: np.ndarray) -> np.ndarray:
        return np.array([float(f"{v:.6g}") for v in x])

    return r6(centre - width / 2), r6(width)


def reference_text(model: RobotModel) -> str:
    """q_d(t) of the rule as ``;``-separated expressions."""
    lo, width = band(model)
    s = f"(1 - cos(2*pi*t/{PERIOD:g}))**2/4"
    return "; ".join(f"{a:.6g} + {w:.6g}*{s}" for a, w in zip(lo, width, strict=True))


def reference_samples(model: RobotModel, samples: int) -> np.ndarray:
    """q_d at ``samples`` times over one period, shape (n, samples)."""
    lo, width = band(model)
    t = np.linspace(0.0, PERIOD, samples)
    s = (1 - np.cos(2 * np.pi * t / PERIOD)) ** 2 / 4
    return lo[:, None] + width[:, None] * s[None, :]


def inertia_samples(model: RobotModel, Q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """M(q_k) stacked, shape (samples, n, n), for Q of shape (n, samples)."""
    from symtdc.lemma2 import inertia_at  # lemma2 loads scipy: not at import (start-up)

    return inertia_at(model, theta, Q.T)


def lemma2_range(Ms: np.ndarray, Mbar: np.ndarray) -> tuple[float, float]:
    """(min, max) of ‖I − M⁻¹ M̄‖₂ over the stacked M (:func:`symtdc.lemma2.norm_range`)."""
    from symtdc.lemma2 import norm_range

    return norm_range(np.linalg.inv(Ms), Mbar)


def design_mbar(model: RobotModel, theta: np.ndarray | None = None) -> np.ndarray:
    """The diagonal M̄ of the rule (:func:`symtdc.lemma2.best_diagonal`; needs cvxpy and
    Clarabel)."""
    from symtdc.lemma2 import best_diagonal, norm_range

    th = model.theta_default if theta is None else theta
    Ms = inertia_samples(model, reference_samples(model, DESIGN_SAMPLES), th)
    Minv = np.linalg.inv(Ms)
    with warnings.catch_warnings():  # "may be inaccurate": the bound is rechecked below
        warnings.simplefilter("ignore", UserWarning)
        try:
            best: np.ndarray | None = best_diagonal(Minv, start=DESIGN_SAMPLES)
        except ParameterError:
            best = None
    if best is None or not norm_range(Minv, best)[1] < 1.0:
        # the solver's answer is not trusted: fall back to the scalar lambda_min(M) I,
        # which meets the bound on every sample (module docstring)
        best = np.full(model.n, min(np.linalg.eigvalsh(M)[0] for M in Ms))
    return np.array([float(f"{0.5 * x:.3g}") for x in best])


def scenario(model: RobotModel, Mbar: tuple[float, ...]) -> Scenario:
    """The scenario of the rule on ``model`` with the designed ``Mbar``."""
    n = model.n
    Q = reference_samples(model, CHECK_SAMPLES)
    Ms = inertia_samples(model, Q, model.theta_default)
    return Scenario(
        reference=reference_text(model),
        q0=tuple(float(x) for x in Q[:, 0]),
        time=2 * PERIOD,
        Mbar=tuple(Mbar),
        KP=(OMEGA**2,) * n,
        KD=(2 * OMEGA,) * n,
        lemma2=lemma2_range(Ms, np.asarray(Mbar, dtype=float)),
        Mdiag=tuple(float(x) for x in np.diag(Ms[0])),
    )


def lemma2_on(
    model: RobotModel,
    reference: Reference,
    time: float,
    Mbar: np.ndarray,
    theta: np.ndarray,
    samples: int = CHECK_SAMPLES,
) -> tuple[float, float]:
    """(min, max) of ‖I − M(q_d(t))⁻¹ M̄‖₂ over ``samples`` times of [0, time]."""
    from symtdc.lemma2 import trajectory_samples

    _, Qt = trajectory_samples(reference, float(time), float(time) / (samples - 1))
    return lemma2_range(inertia_samples(model, Qt.T, theta), np.asarray(Mbar, dtype=float))


def lemma2_line(bounds: tuple[float, float]) -> str:
    """One line reporting the Lemma 2 check."""
    lo, hi = bounds
    verdict = "holds" if hi < 1.0 else "FAILS (max >= 1)"
    return f"Lemma 2 on the reference: ||I - M(q)^-1 Mbar||_2 in [{lo:.4f}, {hi:.4f}]: {verdict}"
