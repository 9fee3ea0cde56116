"""TDC with an adaptive gradient estimator, eqs. (14)–(15), per joint.

    tau = TDE + Mbar [ddq_d + K_D ė + K_P e] + Mbar K̂_GE Δ,   Δ = ė + K_D e + K_P ∫e dt

with K_P = β K_S, K_D = K_S + β, S = ė + K_S e, and K̂_GE = diag(K̂_GE,i) updated by an
adaptive law from :mod:`symtdc.controllers.adaptive` (eq. (14) is garbled; ``printed`` is
the default reading, see docs/controllers.md). K̂_GE(0) = 0 and K̂_GE >= 0.

The same builder with ``velocity="observer"`` is the velocity-free control (21),
:mod:`symtdc.controllers.velocity_free`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from symtdc.controllers.adaptive import AdaptiveInputs, adaptive_law
from symtdc.controllers.base import Controller, Gains
from symtdc.controllers.family import build_family, errors, pole_placement, tdc_torque
from symtdc.controllers.ge import integral_field
from symtdc.controllers.options import BuildOptions
from symtdc.controllers.pole_gains import PROPOSED, PolePlacementGains, per_joint
from symtdc.layout import Field


@dataclass(frozen=True)
class AGEGains(PolePlacementGains):
    """M̄, K_S, β and the adaptive law's α, ψ and μ.

    Parameters
    ----------
    alpha, psi
        α > 0 and ψ > 0 of eq. (14).
    mu
        μ >= 0 of the ``plestan`` law (unused by ``printed``); not in the paper.
    """

    alpha: float = field(default=20.0, metadata={"doc": "alpha of the adaptive law", "unit": "1"})
    psi: float = field(default=1e-3, metadata={"doc": "psi of the adaptive law", "unit": "1"})
    mu: float = field(
        default=1e-2, metadata={"doc": "mu of the plestan law (lower bound)", "unit": "1"}
    )

    def _check_own(self) -> None:
        self._scalar("alpha")
        self._scalar("psi")
        self._scalar("mu", "nonnegative")

    @classmethod
    def paper(cls) -> AGEGains:
        """The proposed control, section 5: β = 20, K_S = diag{5, 10},
        M̄ = diag{0.05, 0.04}, α = 20, ψ = 0.001."""
        return cls(**PROPOSED)  # type: ignore[arg-type]

    @classmethod
    def default(cls, n: int) -> AGEGains:
        """The preset for n = 2; joint 1's values on every joint otherwise."""
        return cls.paper() if n == 2 else cls(**per_joint(cls.paper().values(), n))  # type: ignore[arg-type]


def adaptive_fields(n: int) -> tuple[Field, ...]:
    """z fields of the adaptive gradient estimator."""
    return (
        integral_field(n),
        Field("KGE", n, description="adaptive gradient gain K̂_GE,i (>= 0)"),
        Field("Delta_prev", n, description="Δ at the previous sample"),
        Field("started", 1, description="1 after the first step (Δ_prev valid)"),
    )


def build(options: BuildOptions, gains: Gains) -> Controller:
    """Build the TDC with adaptive gradient estimator (15) with law ``options.adaptive``.

    ``velocity`` and ``observer`` of ``options`` choose the signal source
    (:mod:`symtdc.controllers.family`).
    """
    return build_named("age", options, gains)


def build_named(name: str, options: BuildOptions, gains: Gains) -> Controller:
    """:func:`build` under another controller name (velocity-free, eq. (21))."""
    h, n = options.h, options.n
    update = adaptive_law(str(options.adaptive))

    def law(sig, z, r, p):  # type: ignore[no-untyped-def]
        KP, KD = pole_placement(p)
        e, de = errors(sig, r)
        int_e = z["int_e"] + h * e
        delta = de + KD * e + KP * int_e
        S = de + p["KS"] * e
        delta_prev = ca.if_else(z["started"] > 0.5, z["Delta_prev"], delta)
        K = update(AdaptiveInputs(z["KGE"], S, delta, delta_prev, h), p)
        tau = tdc_torque(sig, r, p, KD, KP, K * delta)
        return tau, {"int_e": int_e, "KGE": K, "Delta_prev": delta, "started": ca.SX(1)}

    return build_family(
        name, options, gains, law_fields=adaptive_fields(n), law=law,
        extra={"adaptive": options.adaptive},
    )  # fmt: skip
