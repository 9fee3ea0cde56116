"""Gains of the pole-placement TDC laws: K_P = β K_S, K_D = K_S + β I.

The pole placement is our reading of eqs. (9)–(15) (docs/choices.md, "Gradient estimator
and pole-placement gains").

The adaptive-gain sliding-mode TDC of ref. [9], the gradient-estimator TDC (13) and the
adaptive one (14)–(15) all take M̄, K_S and β, plus their own gains.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from symtdc import _validate as v
from symtdc.controllers.base import Gains

Vector = tuple[float, ...]

#: the proposed control's gains, section 5
PROPOSED = {"Mbar": (0.05, 0.04), "KS": (5.0, 10.0), "beta": 20.0, "alpha": 20.0, "psi": 1e-3}


@dataclass(frozen=True)
class PolePlacementGains(Gains):
    """M̄, K_S and β.

    Parameters
    ----------
    Mbar
        Diagonal of M̄ (kg m^2), > 0.
    KS
        Diagonal of K_S (1/s), > 0; S = ė + K_S e.
    beta
        β > 0 (1/s).
    """

    Mbar: Vector = field(metadata={"doc": "diagonal of Mbar (kg m^2)", "unit": "kg m^2"})
    KS: Vector = field(metadata={"doc": "diagonal of K_S (1/s)", "unit": "1/s"})
    beta: float = field(
        metadata={"doc": "beta (1/s); K_P = beta K_S, K_D = K_S + beta", "unit": "1/s"}
    )

    def __post_init__(self) -> None:
        mbar, ks = v.diagonal("Mbar", self.Mbar), v.diagonal("KS", self.KS)
        v.same_length(type(self).__name__, Mbar=mbar, KS=ks)
        object.__setattr__(self, "Mbar", mbar)
        object.__setattr__(self, "KS", ks)
        object.__setattr__(self, "beta", v.scalar("beta", self.beta, sign="positive"))
        self._check_own()

    def _check_own(self) -> None:
        """Subclasses validate their own gains here."""

    def _vector(self, name: str, positive_definite: bool = False) -> None:
        val = v.diagonal(name, getattr(self, name), positive_definite=positive_definite)
        v.same_length(type(self).__name__, Mbar=self.Mbar, **{name: val})
        object.__setattr__(self, name, val)

    def _scalar(self, name: str, sign: str = "positive") -> None:
        object.__setattr__(self, name, v.scalar(name, getattr(self, name), sign=sign))


def per_joint(values: dict[str, object], n: int) -> dict[str, object]:
    """Joint 1's entries repeated on n joints (our default for n != 2)."""
    return {k: (x[0],) * n if isinstance(x, tuple) else x for k, x in values.items()}
