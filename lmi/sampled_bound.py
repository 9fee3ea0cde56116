"""What condition 5 predicts with the switching terms: decay of V to a band, and when.

One substep of the error is e⁺ = u + dt (v̄ + r), u = Φ1 e + dt B ΔF (lmi/sampled.py),
with v̄ the switching terms of (22) and r a residual the lemma does not model (the plant's
motion while q is held, an F mismatch beyond C̄), ‖r‖ <= δ. With the certificate's
V(u) − V(e) <= −λ_d ‖e‖² and

- eᵀ P v̄ = −k1 Σ p1_i |e_x1,i| + e_x2ᵀ P2 (v2 + χ sign v1) <= N2 ‖e‖,
  N2 = ‖p2 ∘ (w + χ)‖, w = k1 k2 + k1^γ k3 (|v2_i + χ_i sign v1_i| <= w + χ_i);
- ‖P v̄‖ <= β2 = ‖(p1 k1, p2 ∘ (w + χ))‖, ‖v̄‖_P <= β = ‖(√p1 k1, √p2 ∘ (w + χ))‖;
- ‖A e + B ΔF‖ <= a ‖e‖, a = ‖A‖₂ + C̄,

V(e⁺) = V(u) + 2 dt uᵀ P (v̄ + r) + dt² ‖v̄ + r‖²_P gives, per substep,

    V(e⁺) − V(e) <= g(‖e‖) = −λ_d ‖e‖² + 2 dt b ‖e‖ + dt² β'²,
    b = N2 + p_max δ + dt a (β2 + p_max δ),   β' = β + √p_max δ.

So V falls whenever ‖e‖ > R_d = dt (b + √(b² + λ_d β'²)) / λ_d (as dt → 0, R_d → 2 N2 / Λ,
at most R of eq. (29)); {V <= p_max R_d²} is invariant and attracting, so eventually
‖e‖ <= band = R_d √(p_max / p_min). Not covered: δ itself (the lemma has no
bound on it; the default δ = 0 states the prediction for the lemma's model), and
convergence to zero (the paper's finite-time phases): with sign switching at a finite
step the error chatters in a band of order dt k1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from symtdc.lmi._data import LemmaData
from symtdc.lmi.sampled import SampledVerification
from symtdc.lmi.sampling import Sampling


@dataclass(frozen=True)
class SwitchingBound:
    """The per-substep bound g(r) = −λ_d r² + 2 dt b r + dt² β'² and what follows from it."""

    dt: float
    lambda_d: float
    b: float
    beta: float
    p_min: float
    p_max: float
    residual: float

    @property
    def R_d(self) -> float:
        """V decreases over a substep whenever ‖e‖ > R_d."""
        b, lam, beta = self.b, self.lambda_d, self.beta
        return self.dt * (b + math.sqrt(b * b + lam * beta * beta)) / lam

    @property
    def band(self) -> float:
        """Eventual bound on ‖e‖: R_d √(p_max / p_min)."""
        return self.R_d * math.sqrt(self.p_max / self.p_min)


def switching_bound(
    data: LemmaData,
    sampling: Sampling,
    p1: np.ndarray,
    p2: np.ndarray,
    ver: SampledVerification,
    residual: float = 0.0,
) -> SwitchingBound:
    """The bound of the module docstring for a verified certificate of condition 5.

    Parameters
    ----------
    residual
        δ >= 0, a bound on ‖r‖ (what the lemma does not model), per unit time.
    """
    if not ver.holds or not ver.lambda_d > 0:
        raise ValueError("switching_bound needs a certificate of condition 5 that holds")
    p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
    vmax2 = data.w + data.chi
    k1 = data.k1
    p = np.r_[p1, p2]
    pmax, pmin = float(p.max()), float(p.min())
    beta = float(np.sqrt(np.sum(p1 * k1**2) + np.sum(p2 * vmax2**2)))
    beta2 = float(np.sqrt(np.sum((p1 * k1) ** 2) + np.sum((p2 * vmax2) ** 2)))
    n2 = float(np.linalg.norm(p2 * vmax2))
    a = float(np.linalg.norm(data.A(), 2)) + data.C
    dt = sampling.dt
    b = n2 + pmax * residual + dt * a * (beta2 + pmax * residual)
    return SwitchingBound(dt, ver.lambda_d, b, beta + math.sqrt(pmax) * residual, pmin, pmax,
                          residual)  # fmt: skip
