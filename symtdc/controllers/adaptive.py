"""Adaptive gain laws, per joint, swappable by name.

Each law maps the gain K̂_k−1 and the signals at sample k to K̂_k, and keeps K̂ >= 0 by
projection (K̂_k = max(0, ·)). The continuous laws are discretized by one explicit Euler
step of h.

``printed`` (eq. (14), the reading the proof needs)
    K̂̇_i = (ψ/α) |S_i| − ε_i with ε = Δ̇ = ë + K_D ė + K_P e (eqs. (8), (39)); Δ is not
    differentiated: ε_i h is the increment Δ_k − Δ_{k−1}. This is eq. (14) as printed,
    with ‖S‖ taken per joint, and it is exactly the law that turns eq. (42) into (43).
``s-only``
    K̂̇_i = (ψ/α) |S_i|: eq. (14) with the "− ε" read as OCR debris. K̂ then only grows,
    at ψ/α = 5e-5 per unit of |S| and second with the paper's values.
``plestan``
    The law of ref. [9]'s family (Plestan et al. 2010; docs/choices.md, "The comparison
    controller of ref. [9]"), per joint:
    K̂̇_i = (1/α) |S_i| sgn(|S_i| − ψ) while K̂_i > μ, and K̂̇_i = μ otherwise.

Ref. [9]'s own law (Baek, Jin and Han 2016) could not be found; see docs/controllers.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from symtdc.errors import UnknownNameError


@dataclass(frozen=True)
class AdaptiveInputs:
    """What a law may use at sample k (all per-joint columns)."""

    K: ca.SX
    S: ca.SX
    Delta: ca.SX
    Delta_prev: ca.SX
    h: float


AdaptiveLaw = Callable[[AdaptiveInputs, dict[str, ca.SX]], ca.SX]


def printed(a: AdaptiveInputs, p: dict[str, ca.SX]) -> ca.SX:
    """Eq. (14) read with ε = Δ̇ (module docstring)."""
    step = a.h * p["psi"] / p["alpha"] * ca.fabs(a.S) - (a.Delta - a.Delta_prev)
    return ca.fmax(0, a.K + step)


def s_only(a: AdaptiveInputs, p: dict[str, ca.SX]) -> ca.SX:
    """Eq. (14) without its − ε (module docstring)."""
    return ca.fmax(0, a.K + a.h * p["psi"] / p["alpha"] * ca.fabs(a.S))


def plestan(a: AdaptiveInputs, p: dict[str, ca.SX]) -> ca.SX:
    """Plestan-type law of ref. [9]'s family (module docstring)."""
    s = ca.fabs(a.S)
    rate = ca.if_else(a.K > p["mu"], s * ca.sign(s - p["psi"]) / p["alpha"], p["mu"])
    return ca.fmax(0, a.K + a.h * rate)


#: name -> (law, needs Δ); laws without Δ also serve the sliding-mode controller.
ADAPTIVE_LAWS: dict[str, tuple[AdaptiveLaw, bool]] = {
    "printed": (printed, True),
    "s-only": (s_only, False),
    "plestan": (plestan, False),
}


def adaptive_law(name: str, allowed: tuple[str, ...] | None = None) -> AdaptiveLaw:
    """The law registered as ``name`` (restricted to ``allowed`` when given)."""
    names = tuple(ADAPTIVE_LAWS) if allowed is None else allowed
    if name not in names:
        raise UnknownNameError(f"adaptive law: unknown {name!r}; expected one of {list(names)}")
    return ADAPTIVE_LAWS[name][0]


__all__ = ["ADAPTIVE_LAWS", "AdaptiveInputs", "adaptive_law", "plestan", "printed", "s_only"]
