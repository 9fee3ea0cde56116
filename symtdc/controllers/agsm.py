"""Adaptive-gain sliding-mode TDC of ref. [9] (Baek, Jin and Han 2016), per joint.

    tau = TDE + Mbar [ddq_d + K_D ė + K_P e + K̂ sgn(S)],   S = ė + K_S e

with K_P = β K_S, K_D = K_S + β I, so that the ideal closed loop is Ṡ = −β S − K̂ sgn(S).
Ref. [9]'s own adaptive law could not be found (docs/controllers.md); the default is the
Plestan-type law of docs/choices.md ("The comparison controller of ref. [9]") with
K̄ = 1/α, and the law is swappable by name.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from symtdc.controllers.age import ADAPTIVE_LAWS, AdaptiveInputs
from symtdc.controllers.base import Controller, Gains, gain, per_joint
from symtdc.controllers.family import (
    BuildOptions,
    PolePlacementGains,
    build_family,
    errors,
    pole_placement,
    tdc_torque,
)
from symtdc.layout import Field

#: laws that need no gradient-estimator signal
AGSM_LAWS: tuple[str, ...] = ("plestan",)


@dataclass(frozen=True)
class AGSMGains(PolePlacementGains):
    """M̄, K_S, β, and α, ψ, μ of the adaptive switching gain (μ is ours, not [9]'s)."""

    alpha: float = gain("alpha; gain growth rate 1/alpha", "1", "> 0", default=20.0)
    psi: float = gain("psi, half-width of the S vicinity", "1", "> 0", default=1e-3)
    mu: float = gain("mu, lower bound of the switching gain", "1", ">= 0", default=1e-2)

    @classmethod
    def printed(cls) -> AGSMGains:
        """Section 5 as printed: K_S = diag{5, 5}, β = 85, α = 20, ψ = 0.001 and
        M̄ = diag{1, 0.9}, which fails Lemma 2 on the paper's arm (docs/choices.md)."""
        return cls(Mbar=(1.0, 0.9), KS=(5.0, 5.0), beta=85.0, alpha=20.0, psi=1e-3)

    @classmethod
    def paper(cls) -> AGSMGains:
        """Section 5 with the erratum M̄ = diag{0.1, 0.09} (a decimal slip in the printed
        diag{1, 0.9}; evidence in docs/choices.md); the other gains as printed."""
        return cls.printed().replace(Mbar=(0.1, 0.09))  # type: ignore[return-value]

    @classmethod
    def default(cls, n: int) -> AGSMGains:
        """The preset (:meth:`paper`, with the erratum) for n = 2; for n != 2 M̄ = 0.05 per
        joint (as conventional TDC), joint 1's other gains on every joint."""
        if n == 2:
            return cls.paper()
        return cls(**{**per_joint(cls.paper().values(), n), "Mbar": (0.05,) * n})  # type: ignore[arg-type]


def build(options: BuildOptions, gains: Gains) -> Controller:
    """Build the adaptive-gain sliding-mode TDC with law ``options.adaptive``."""
    h, n = options.h, options.n
    update = ADAPTIVE_LAWS[str(options.adaptive)]

    def law(sig, z, r, p):  # type: ignore[no-untyped-def]
        KP, KD = pole_placement(p)
        e, de = errors(sig, r)
        S = de + p["KS"] * e
        K = update(AdaptiveInputs(z["K"], S, 0 * S, 0 * S, h), p)
        return tdc_torque(sig, r, p, KD, KP, K * ca.sign(S)), {"K": K}

    return build_family(
        "agsm", options, gains,
        law_fields=(Field("K", n, description="adaptive switching gain K̂_i (>= 0)"),),
        law=law, extra={"adaptive": options.adaptive},
    )  # fmt: skip
