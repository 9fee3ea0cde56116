"""The default scenario of a URDF robot: reference, initial state, gains, Lemma 2.

The rule (docs/robots.md, docs/choices.md):

* **Reference.** Each joint moves in a band of width A_i = min(1 rad, half its range)
  centred in its limits (centre 0 without limits):
  q_d,i(t) = q_lo,i + A_i s(t), s(t) = (1 - cos(2 pi t / T_p))^2 / 4, period T_p = 5 s.
  s(0) = s'(0) = s''(0) = 0, so the robot starts at rest on the reference
  (q(0) = q_d(0), dq(0) = 0) with no jump in the desired acceleration either.
* **Observer gains.** ``symtdc lmi design`` for n joints at h = 1 ms, one substep,
  F = paper (C̄ = 0: F does not depend on x̂2, docs/lmi.md §8), all five conditions of
  Lemma 1 (:func:`symtdc.lmi.robots.design_observer`); rounded to 4 significant digits,
  k1 up to 1e-4. The design depends on n only: :data:`OBSERVER_BY_N` holds it for n ≤ 8.
* **M̄.** The diagonal that minimises the worst Lemma 2 norm max_k ‖I − M(q_k)⁻¹ M̄‖₂
  over 51 samples q_k of one period and over the box the reference spans (the samples of
  ``symtdc tde check``, by cutting planes) **subject to** the sampled TDE loop condition of the
  deployed velocity-free loop (observer on ``difference``, the designed observer gains;
  :mod:`symtdc.sampled_tde`): every eigenvalue of M(q_k)⁻¹M̄ ≤ 0.98 λ_lim, where λ_lim
  is the largest eigenvalue for which that loop is stable (0.73 at h = 1 ms), i.e.
  M̄ ⪯ 0.98 λ_lim M_k. Both the norm and the constraint are convex in M̄ (an SDP, cvxpy
  with Clarabel), and s D*/2 of the unconstrained optimum D* is feasible for small s
  (‖I − sX‖ ≤ 1 − s + s‖I − X‖); rounded to 3 significant digits. The former rule
  (half the unconstrained optimum) put λ_max at 0.98 on the Panda and the double
  pendulum, where the velocity-free loop on encoders diverges (docs/robots.md,
  "Why velocity-free diverged on encoders").
  ``Robot.Mbar`` in :data:`symtdc.models.urdf.robots.ROBOTS` and :data:`OBSERVER_BY_N`
  hold the results and tests recompute them.
* **K_S** (laws with pole-placement gains: agsm, ge, age, velocity-free): the largest
  K_S ≤ 5 (the preset) for which the lower end λ_lo of the same loop's stable interval is
  at most half the smallest eigenvalue of M(q_k)⁻¹M̄ on the design samples. Below λ_lo
  the estimate (time constant h / λ) is slower than the error dynamics and a slow mode
  grows; λ_lo grows with K_S (about 0.0008 K_S at h = 1 ms). The half leaves room for a
  payload (2 kg on the Panda lowers the smallest eigenvalue from 0.0035 to 0.0022).
  ``Robot.KS`` holds it, 2 significant digits rounded down, and a test recomputes it.
* **K_P, K_D.** Critically damped error dynamics (5) at ω = 10 rad/s: K_P = ω²,
  K_D = 2ω on every joint (tdc; the other TDC laws keep their β and K_S of the rule). For a law
  without M̄ whose K_P, K_D are torques per error (``pd-gravity``): the same ω on the
  diagonal of M(q_d(0)), K_P = ω² M_ii, K_D = 2ω M_ii.
* **Lemma 2 check.** ‖I − M⁻¹ M̄‖₂ on 401 samples of the period, min and max reported;
  ``simulate`` adds Lemma 1 and the sampled TDE loop
  (:func:`symtdc.lmi.robots.certificate_lines`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from symtdc.errors import ParameterError
from symtdc.models.base import RobotModel
from symtdc.reference import Reference

PERIOD = 5.0
BAND = 1.0
OMEGA = 10.0
DESIGN_SAMPLES = 51
CHECK_SAMPLES = 401
#: box samples of the M̄ design: those of ``symtdc tde check`` (its default count)
BOX_SAMPLES = 2000
#: sample time and observer substeps the scenario's observer is designed for
H = 1e-3
SUBSTEPS = 1
#: the largest eigenvalue of M⁻¹M̄ the M̄ design allows, as a fraction of λ_lim
LAM_MARGIN = 0.98
#: the observer gains of the rule for n = 1 … 8 joints (``symtdc lmi design --links n``:
#: C̄ = 0, h = 1 ms, one substep; 4 significant digits, k1 up); a test recomputes them
OBSERVER_BY_N: dict[int, dict[str, Any]] = {
    len(L1): {"T": (T,) * len(L1), "L1": L1, "L2": L2, "k1": 0.0422}
    for T, L1, L2 in (
        (16.0, (807.4,), (35.43,)),
        (22.63, (1014.0, 1014.0), (140.6, 140.6)),
        (27.71, (1019.0, 1020.0, 1020.0), (145.7, 146.1, 146.1)),
        (32.0, (1057.0,) * 4, (278.2, 279.3, 279.3, 279.3)),
        (35.78, (1026.0, *(1024.0,) * 4), (285.1, *(292.2,) * 4)),
        (39.19, (1077.0, *(1074.0,) * 5), (302.0, 361.2, 361.1, 361.1, 361.2, 361.2)),
        (42.33, (1129.0,) * 7, (518.0, *(518.5,) * 6)),
        (45.25, (1121.0, *(1057.0,) * 7), (313.7, *(365.5,) * 7)),
    )
}
#: K_S keeps the loop's lower limit λ_lo at most this fraction of the smallest eigenvalue
LOW_MARGIN = 0.5
#: K_S of the law's preset for n != 2 (joint 1's of the paper), the largest K_S allowed
KS_PRESET = 5.0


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
    observer
        The observer gains (T, L1, L2, k1 by name) of the scenario, () for none.
    KS
        Diagonal K_S of the laws with pole-placement gains, () for their preset.
    """

    reference: str
    q0: tuple[float, ...]
    time: float
    Mbar: tuple[float, ...]
    KP: tuple[float, ...]
    KD: tuple[float, ...]
    lemma2: tuple[float, float]
    Mdiag: tuple[float, ...] = ()
    observer: tuple[tuple[str, Any], ...] = ()
    KS: tuple[float, ...] = ()

    def gains_for(self, names: tuple[str, ...]) -> dict[str, tuple[float, ...]]:
        """The scenario's values for a gains class with these field names (docstring rule)."""
        obs = {k: x for k, x in self.observer if k in names}
        if "KS" in names and self.KS:
            obs["KS"] = self.KS
        if "Mbar" in names:
            out = {"Mbar": self.Mbar, **obs}
            if "KP" in names and "KD" in names:
                out.update(KP=self.KP, KD=self.KD)
            return out
        if "KP" in names and "KD" in names:  # torque units (N m/rad)
            return {
                "KP": tuple(OMEGA**2 * m for m in self.Mdiag),
                "KD": tuple(2 * OMEGA * m for m in self.Mdiag),
                **obs,
            }
        return obs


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
    lo, A = (np.array([float(f"{v:.6g}") for v in x]) for x in (centre - width / 2, width))
    return lo, A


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


def _loops(n: int, observer: dict[str, Any], KS: float | None = None) -> Any:
    """The one-joint velocity-free loops on the observer with ``difference`` sensing,
    these observer gains (and K_S), at h = :data:`H`."""
    from symtdc.controllers.table import gains_class
    from symtdc.sampled_tde import one_joint_loops

    gains = gains_class("velocity-free", "observer").default(n).replace(**observer)
    if KS is not None:
        gains = gains.replace(KS=(KS,) * n)
    return one_joint_loops(
        "velocity-free", gains, velocity="observer", measurement="difference", h=H
    )


def loop_limit(n: int, observer: dict[str, Any]) -> float:
    """λ_lim: the largest eigenvalue of M⁻¹M̄ for which the velocity-free loop on the
    observer with ``difference`` sensing and these observer gains is stable
    (:func:`symtdc.sampled_tde.stable_limit`)."""
    from symtdc.sampled_tde import stable_limit

    limit = stable_limit(_loops(n, observer), 0.1)
    return 2.0 if limit is None else limit


def design_mbar(
    model: RobotModel, lam_max: float, theta: np.ndarray | None = None
) -> np.ndarray:
    """The diagonal M̄ of the rule: min worst Lemma 2 norm over the design samples and
    the box the reference spans, with every eigenvalue of M⁻¹M̄ ≤ ``lam_max`` on the
    design samples (module docstring; cvxpy, Clarabel). Feasible: s D*/2 of the
    unconstrained optimum D* meets both for s small enough.

    The box enters by cutting planes: its samples as ``symtdc tde check`` draws them
    (:func:`symtdc.lemma2.box_samples`, same count and seed), and each round adds the 20
    worst and the worst refined by L-BFGS-B, until no box point exceeds the optimum by
    more than 1e-6 (at most 8 rounds).
    """
    import cvxpy as cp
    from scipy import optimize

    from symtdc.lemma2 import _norms, box_samples, inertia_at

    th = model.theta_default if theta is None else theta
    Ms = inertia_samples(model, reference_samples(model, DESIGN_SAMPLES), th)
    lo, width = band(model)
    Qb = box_samples(lo + width, BOX_SAMPLES, 0, lo)  # the band: the span of q_d
    Minv_b = np.linalg.inv(inertia_at(model, th, Qb))
    eye = np.eye(model.n)
    d = cp.Variable(model.n, pos=True)
    t = cp.Variable()
    base = []
    for M in Ms:
        Mi = np.linalg.inv(M)
        base += [cp.sigma_max(eye - Mi @ cp.diag(d)) <= t, lam_max * M - cp.diag(d) >> 0]
    cuts: list[np.ndarray] = []
    best = None
    for _ in range(8):
        cons = base + [cp.sigma_max(eye - Mi @ cp.diag(d)) <= t for Mi in cuts]
        prob = cp.Problem(cp.Minimize(t), cons)
        with warnings.catch_warnings():  # "may be inaccurate": the bounds are rechecked
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver="CLARABEL")
        if d.value is None or t.value is None or not float(t.value) < 1:
            raise ParameterError(f"M̄ design: the program failed ({prob.status})")
        best = np.maximum(np.asarray(d.value, dtype=float), 1e-12)
        nb = _norms(Minv_b, best)
        k = int(np.argmax(nb))

        def neg(q: np.ndarray, mbar: np.ndarray = best) -> float:
            Mi = np.linalg.inv(inertia_at(model, th, q.reshape(1, -1)))
            return -float(_norms(Mi, mbar)[0])

        res = optimize.minimize(
            neg, Qb[k], method="L-BFGS-B", bounds=list(zip(lo, lo + width, strict=True))
        )
        refined = np.clip(res.x, lo, lo + width)
        if max(nb[k], -float(res.fun)) <= float(t.value) + 1e-6:
            break
        cuts += [Minv_b[j] for j in np.argsort(nb)[::-1][:20]]
        cuts.append(np.linalg.inv(inertia_at(model, th, refined.reshape(1, -1)))[0])
    assert best is not None
    return np.array([float(f"{x:.3g}") for x in best])


def observer_for(n: int) -> dict[str, Any]:
    """The observer gains of the rule for n joints. The design depends on n only (C̄ = 0,
    h and substeps fixed): :data:`OBSERVER_BY_N` holds it for n ≤ 8 (a test recomputes
    the table with :func:`symtdc.lmi.robots.design_observer`); for larger n, {} (the
    preset, uncertified: ``symtdc lmi design --links n`` designs them)."""
    return dict(OBSERVER_BY_N.get(n, {}))


def lower_limit_at(n: int, observer: dict[str, Any], KS: float) -> float:
    """λ_lo: the smallest eigenvalue of M⁻¹M̄ from which the velocity-free loop on the
    observer with ``difference`` sensing, these observer gains and this K_S is stable
    (:func:`symtdc.sampled_tde.lower_limit`)."""
    from symtdc.sampled_tde import lower_limit

    return lower_limit(_loops(n, observer, KS), 0.1)


def design_ks(model: RobotModel, Mbar: tuple[float, ...], observer: dict[str, Any]) -> float:
    """K_S of the rule: the largest K_S ≤ 5 with λ_lo(K_S) ≤ ½ λ_min(M⁻¹M̄) on the design
    samples (module docstring); bisection (λ_lo grows with K_S), 2 significant digits,
    rounded down."""
    from symtdc.sampled_tde import eig_range

    Ms = inertia_samples(model, reference_samples(model, DESIGN_SAMPLES), model.theta_default)
    target = LOW_MARGIN * eig_range(Ms, np.asarray(Mbar, dtype=float))[0]
    if lower_limit_at(model.n, observer, KS_PRESET) <= target:
        return KS_PRESET
    a, b = 0.0, KS_PRESET
    for _ in range(20):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if lower_limit_at(model.n, observer, mid) <= target else (a, mid)
    digits = 10 ** (np.floor(np.log10(a)) - 1)
    return float(f"{np.floor(a / digits) * digits:.2g}")


def design_scenario_gains(
    model: RobotModel,
) -> tuple[tuple[float, ...], dict[str, Any], float]:
    """(M̄, observer gains, K_S) of the rule for ``model`` (module docstring)."""
    observer = observer_for(model.n)
    lam = LAM_MARGIN * loop_limit(model.n, observer)
    Mbar = tuple(float(x) for x in design_mbar(model, lam))
    return Mbar, observer, design_ks(model, Mbar, observer)


def scenario(
    model: RobotModel,
    Mbar: tuple[float, ...],
    observer: dict[str, Any] | None = None,
    KS: float | None = None,
) -> Scenario:
    """The scenario of the rule on ``model`` with the designed ``Mbar``, observer and K_S."""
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
        observer=tuple(sorted((observer or {}).items())),
        KS=() if KS is None else (float(KS),) * n,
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

