"""Conventional TDC, eq. (6).

    tau = tau_{t-L} - Mbar ddq_{t-L} + Mbar [ddq_d + K_D (dq_d - dq) + K_P (q_d - q)]

The first two terms are the time delay estimate of N (eq. (4)); the bracket injects the
desired error dynamics (5).
"""

from __future__ import annotations

from dataclasses import dataclass

from symtdc.controllers.base import Controller, Gains, Vector, gain
from symtdc.controllers.family import BuildOptions, build_family, tdc_torque


@dataclass(frozen=True)
class TDCGains(Gains):
    """Gains of eq. (6), each a diagonal given by its entries.

    Parameters
    ----------
    Mbar
        Diagonal positive-definite constant inertia estimate M̄ (kg m^2). A square
        matrix is accepted if it is diagonal.
    KD, KP
        Diagonal gains of the desired error dynamics (5), >= 0.
    """

    Mbar: Vector = gain("diagonal of Mbar (kg m^2)", "kg m^2")
    KD: Vector = gain("diagonal of K_D (1/s)", "1/s", "diagonal >= 0")
    KP: Vector = gain("diagonal of K_P (1/s^2)", "1/s^2", "diagonal >= 0")

    @classmethod
    def paper(cls) -> TDCGains:
        """Section 5: K_D = diag{80, 60}, K_P = diag{200, 180}, M̄ = diag{0.5, 0.4}."""
        return cls(Mbar=(0.5, 0.4), KD=(80.0, 60.0), KP=(200.0, 180.0))

    @classmethod
    def default(cls, n: int) -> TDCGains:
        """The paper's gains for n = 2; otherwise M̄ = 0.05, K_D = 80, K_P = 200 per joint.

        For n != 2 this is our choice (docs/choices.md): joint 1's K_D and K_P, with an M̄
        small enough that conventional TDC stays bounded on the default n-link arm.
        """
        if n == 2:
            return cls.paper()
        return cls(Mbar=(0.05,) * n, KD=(80.0,) * n, KP=(200.0,) * n)


def build(options: BuildOptions, gains: Gains) -> Controller:
    """Build conventional TDC, eq. (6), as a contract :class:`Controller`.

    ``options`` as resolved by the controller table (:mod:`symtdc.controllers.table`):
    ``velocity="observer"`` takes q̇ and q̈_{t−L} from the observer (18), and ``gains``
    then include the observer's (:mod:`symtdc.controllers.family`).
    """

    def law(sig, z, r, p):  # type: ignore[no-untyped-def]
        return tdc_torque(sig, r, p, p["KD"], p["KP"], 0), {}

    return build_family("tdc", options, gains, law_fields=(), law=law)


__all__ = ["TDCGains", "build"]
