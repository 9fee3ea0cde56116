"""Conventional TDC, eq. (6).

    tau = tau_{t-L} - Mbar ddq_{t-L} + Mbar [ddq_d + K_D (dq_d - dq) + K_P (q_d - q)]

The first two terms are the time delay estimate of N (eq. (4)); the bracket injects the
desired error dynamics (5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from symtdc import _validate as v
from symtdc.controllers.base import Controller, Gains, make_controller
from symtdc.controllers.tde import Measurement, TDEFrontEnd

Vector = tuple[float, ...]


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

    Mbar: Vector = field(metadata={"doc": "diagonal of Mbar (kg m^2)"})
    KD: Vector = field(metadata={"doc": "diagonal of K_D (1/s)"})
    KP: Vector = field(metadata={"doc": "diagonal of K_P (1/s^2)"})

    def __post_init__(self) -> None:
        mbar = v.diagonal("Mbar", self.Mbar)
        kd = v.diagonal("KD", self.KD, positive_definite=False)
        kp = v.diagonal("KP", self.KP, positive_definite=False)
        v.same_length("TDCGains", Mbar=mbar, KD=kd, KP=kp)
        object.__setattr__(self, "Mbar", mbar)
        object.__setattr__(self, "KD", kd)
        object.__setattr__(self, "KP", kp)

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


def build_tdc(
    n: int = 2,
    h: float = 1e-3,
    gains: TDCGains | None = None,
    measurement: Measurement = "ideal",
    delay_steps: int = 1,
    warm_start: bool = True,
) -> Controller:
    """Build conventional TDC, eq. (6), as a contract :class:`Controller`.

    Parameters
    ----------
    n
        Number of joints.
    h
        Sample time (s).
    gains
        Gains; the paper's preset when ``None`` (n = 2).
    measurement
        ``"ideal"`` or ``"difference"``, see :mod:`symtdc.controllers.tde`.
    delay_steps
        d in L = d h.
    warm_start
        Fill the measurement history from the first measurement
        (:mod:`symtdc.controllers.tde`).
    """
    gains = gains if gains is not None else TDCGains.default(n)
    fe = TDEFrontEnd(n, h, delay_steps, measurement, warm_start)

    def law(z, y, r, p):  # type: ignore[no-untyped-def]
        s = fe.signals(z, y)
        tde = s.tau_L - p["Mbar"] * s.ddq_L
        desired = r["ddqd"] + p["KD"] * (r["dqd"] - s.dq) + p["KP"] * (r["qd"] - s.q)
        tau = tde + p["Mbar"] * desired
        return tau, fe.update(z, y, tau)

    return make_controller(
        "tdc", n, fe.h, fe.delay_steps, gains, fe.z_fields(), fe.y_fields(), law, fe.options()
    )


__all__ = ["TDCGains", "build_tdc"]
