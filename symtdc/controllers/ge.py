"""TDC with a gradient estimator, eq. (13), with a fixed gain K_GE.

    tau = TDE + Mbar [ddq_d + K_D ė + K_P e] + Mbar K_GE Δ,   Δ = ė + K_D e + K_P ∫e dt

Eq. (12) integrates to ε̂ = K_GE Δ; the fragments of (13) garbled by OCR are read that
way (docs/choices.md, "Gradient estimator and pole-placement gains"). ∫e is accumulated
as ∫e_k = ∫e_{k−1} + h e_k.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from symtdc.controllers.base import Controller, Gains
from symtdc.controllers.family import build_family, errors, pole_placement, tdc_torque
from symtdc.controllers.options import BuildOptions
from symtdc.controllers.pole_gains import PROPOSED, PolePlacementGains, Vector, per_joint
from symtdc.layout import Field


@dataclass(frozen=True)
class GEGains(PolePlacementGains):
    """M̄, K_S, β and the fixed gradient gain K_GE (diagonal, >= 0)."""

    KGE: Vector = field(
        default=(1.0, 1.0), metadata={"doc": "diagonal of K_GE (fixed)", "unit": "1/s"}
    )

    def _check_own(self) -> None:
        self._vector("KGE")

    @classmethod
    def paper(cls) -> GEGains:
        """The proposed control's M̄, K_S and β (section 5) with K_GE = I (our choice: the
        paper gives no fixed K_GE)."""
        return cls(**{k: PROPOSED[k] for k in ("Mbar", "KS", "beta")}, KGE=(1.0, 1.0))  # type: ignore[arg-type]

    @classmethod
    def default(cls, n: int) -> GEGains:
        """The preset for n = 2; joint 1's values on every joint otherwise."""
        return cls.paper() if n == 2 else cls(**per_joint(cls.paper().values(), n))  # type: ignore[arg-type]


def integral_field(n: int) -> Field:
    """z field of ∫e dt."""
    return Field("int_e", n, description="integral of e = q_d - q (rad s)")


def build(options: BuildOptions, gains: Gains) -> Controller:
    """Build the TDC with gradient estimator (13); ``options`` as
    :func:`symtdc.controllers.tdc.build`."""
    h = options.h

    def law(sig, z, r, p):  # type: ignore[no-untyped-def]
        KP, KD = pole_placement(p)
        e, de = errors(sig, r)
        int_e = z["int_e"] + h * e
        delta = de + KD * e + KP * int_e
        return tdc_torque(sig, r, p, KD, KP, p["KGE"] * delta), {"int_e": int_e}

    return build_family("ge", options, gains, law_fields=(integral_field(options.n),), law=law)
