"""Physical parameters of a planar serial arm, and the paper's preset.

The parameters are packed into one flat vector ``theta`` that every model Function takes
as an input, so one Function serves parameter sweeps.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from symtdc import _validate as v
from symtdc._outputs import record
from symtdc.errors import UnknownNameError
from symtdc.layout import Field, Layout

Vector = tuple[float, ...]


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of an n-link planar arm (SI units).

    Parameters
    ----------
    m
        Link masses m_i (kg), > 0.
    l
        Link lengths l_i (m), > 0.
    lc
        Distance from joint i to the centre of mass of link i (m), >= 0.
        ``None`` puts a point mass at the link end (lc = l), as in the paper.
    I
        Link inertias about their centres of mass (kg m^2), >= 0. ``None`` gives 0.
    g
        Gravitational acceleration (m/s^2), acting along -y; q1 is measured from +x.
    Fc
        Coulomb friction levels (N m), f = Fc sign(dq) + Fv dq.
    Fv
        Viscous friction coefficients (N m s/rad), >= 0.
    """

    m: Vector
    l: Vector
    lc: Vector | None = None
    I: Vector | None = None
    g: float = 9.8
    Fc: Vector | None = None
    Fv: Vector | None = None

    def __post_init__(self) -> None:
        m = v.vector("m", self.m, sign="positive")
        n = len(m)
        l_ = v.vector("l", self.l, n=n, sign="positive")
        lc = l_ if self.lc is None else v.vector("lc", self.lc, n=n, sign="nonnegative")
        inertia = (0.0,) * n if self.I is None else v.vector("I", self.I, n=n, sign="nonnegative")
        fc = (0.0,) * n if self.Fc is None else v.vector("Fc", self.Fc, n=n, sign="nonnegative")
        fv = (0.0,) * n if self.Fv is None else v.vector("Fv", self.Fv, n=n, sign="nonnegative")
        for name, val in (("m", m), ("l", l_), ("lc", lc), ("I", inertia), ("Fc", fc), ("Fv", fv)):
            object.__setattr__(self, name, val)
        object.__setattr__(self, "g", v.scalar("g", self.g))

    @property
    def n(self) -> int:
        """Number of links."""
        return len(self.m)

    @classmethod
    def paper(cls) -> ArmParams:
        """Section 5 of the paper: m1 = m2 = 0.5, l1 = 1, l2 = 0.8, g = 9.8, Fc = 0.02."""
        return cls(m=(0.5, 0.5), l=(1.0, 0.8), g=9.8, Fc=(0.02, 0.02))

    @classmethod
    def default(cls, n: int) -> ArmParams:
        """The paper's arm for n = 2; for other n, m_i = 0.5, l_1 = 1 and l_i = 0.8 after.

        This extension to n links is our choice (docs/models.md).
        """
        n = v.positive_int("links", n)
        return cls(m=(0.5,) * n, l=(1.0,) + (0.8,) * (n - 1), g=9.8, Fc=(0.02,) * n)

    def replace(self, **changes: object) -> ArmParams:
        """Return a copy with some fields replaced (validated again)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise UnknownNameError(f"unknown arm parameter(s) {unknown}; expected {sorted(names)}")
        if "l" in changes and "lc" not in changes and self.lc == self.l:
            changes["lc"] = None  # point masses stay at the (new) link ends
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def sizes(self) -> dict[str, int | None]:
        """Entries of each parameter by name; None for one value for the whole arm (g)."""
        return {f.name: None if f.name == "g" else self.n for f in dataclasses.fields(self)}

    def pack(self) -> np.ndarray:
        """Flat parameter vector ``theta`` in the order of :func:`arm_layout`."""
        return arm_layout(self.n).pack(dataclasses.asdict(self))

    #: Plain-JSON view
    as_dict = record


def arm_layout(n: int) -> Layout:
    """Layout of ``theta`` for an n-link arm."""
    return Layout(
        (
            Field("m", n, description="link masses (kg)"),
            Field("l", n, description="link lengths (m)"),
            Field("lc", n, description="joint-to-centre-of-mass distances (m)"),
            Field("I", n, description="link inertias about the centre of mass (kg m^2)"),
            Field("g", 1, description="gravitational acceleration (m/s^2)"),
            Field("Fc", n, description="Coulomb friction (N m)"),
            Field("Fv", n, description="viscous friction (N m s/rad)"),
        )
    )
