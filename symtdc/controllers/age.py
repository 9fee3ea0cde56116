"""The gradient-estimator TDCs: a fixed K_GE (13), an adaptive K̂_GE (14)–(15) with its
adaptive laws, and the adaptive one on the observer, the velocity-free control (21).

Fixed gain, eq. (13), row ``ge``:

    tau = TDE + Mbar [ddq_d + K_D ė + K_P e] + Mbar K_GE Δ,   Δ = ė + K_D e + K_P ∫e dt

Eq. (12) integrates to ε̂ = K_GE Δ; the fragments of (13) garbled by OCR are read that
way (docs/choices.md, "Gradient estimator and pole-placement gains"). ∫e is accumulated
as ∫e_k = ∫e_{k−1} + h e_k.

Adaptive gain, eqs. (14)–(15), per joint, row ``age``:

    tau = TDE + Mbar [ddq_d + K_D ė + K_P e] + Mbar K̂_GE Δ

with K_P = β K_S, K_D = K_S + β, S = ė + K_S e, and K̂_GE = diag(K̂_GE,i) updated by an
adaptive law of :data:`ADAPTIVE_LAWS` (eq. (14) is garbled; ``printed`` is the default
reading, see docs/controllers.md). K̂_GE(0) = 0 and K̂_GE >= 0.

Velocity-free, eq. (21), row ``velocity-free``: the same law on the observer (18),

    tau = tau_{t-L} - Mbar ddq̂_{t-L} + Mbar [ddq_d + K_D (dq_d - dq̂) + K_P (q_d - q)]
          + Mbar K̂_GE (ė̂ + K_D e + K_P ∫e dt)

with dq̂ and ddq̂ from the observer (docs/controllers.md). It measures q only (plus, for
F = ``paper``/``tde`` with the ``ideal`` measurement, the delayed acceleration F is built
from). That it runs on the observer only is its row of the controller table
(``velocities=("observer",)``), checked there.

Adaptive laws, swappable by name. Each law maps the gain K̂_k−1 and the signals at
sample k to K̂_k, and keeps K̂ >= 0 by projection (K̂_k = max(0, ·)). The continuous laws
are discretized by one explicit Euler step of h.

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

from symtdc.controllers.base import Controller, Gains, TDESignals, Vector, gain
from symtdc.controllers.family import (
    PROPOSED,
    Blocks,
    BuildOptions,
    PolePlacementGains,
    build_family,
    errors,
    pole_placement,
    tdc_torque,
)
from symtdc.layout import Field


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


#: name -> law; a row's ``adaptive_laws`` names the ones it takes (checked by the table,
#: :meth:`~symtdc.controllers.table.ControllerSpec.choose`)
ADAPTIVE_LAWS: dict[str, AdaptiveLaw] = {"printed": printed, "s-only": s_only, "plestan": plestan}


@dataclass(frozen=True)
class GEGains(PolePlacementGains):
    """M̄, K_S, β and the fixed gradient gain K_GE (diagonal, >= 0)."""

    KGE: Vector = gain("diagonal of K_GE (fixed)", "1/s", "diagonal >= 0", default=(1.0, 1.0))

    @classmethod
    def paper(cls) -> GEGains:
        """The proposed control's M̄, K_S and β (section 5) with K_GE = I (our choice: the
        paper gives no fixed K_GE)."""
        return cls(**{k: PROPOSED[k] for k in ("Mbar", "KS", "beta")}, KGE=(1.0, 1.0))  # type: ignore[arg-type]


def integral_field(n: int) -> Field:
    """z field of ∫e dt."""
    return Field("int_e", n, description="integral of e = q_d - q (rad s)")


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

    alpha: float = gain("alpha of the adaptive law", "1", "> 0", default=20.0)
    psi: float = gain("psi of the adaptive law", "1", "> 0", default=1e-3)
    mu: float = gain("mu of the plestan law (lower bound)", "1", ">= 0", default=1e-2)

    @classmethod
    def paper(cls) -> AGEGains:
        """The proposed control, section 5: β = 20, K_S = diag{5, 10},
        M̄ = diag{0.05, 0.04}, α = 20, ψ = 0.001."""
        return cls(**PROPOSED)  # type: ignore[arg-type]


def _gradient(
    sig: TDESignals, z: Blocks, r: Blocks, p: Blocks, h: float
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """K_P, K_D, e, ė, ∫e_k = ∫e_{k−1} + h e_k and Δ = ė + K_D e + K_P ∫e at sample k."""
    KP, KD = pole_placement(p)
    e, de = errors(sig, r)
    int_e = z["int_e"] + h * e
    return KP, KD, e, de, int_e, de + KD * e + KP * int_e


def build_ge(options: BuildOptions, gains: Gains) -> Controller:
    """Build the TDC with gradient estimator (13), row ``ge``."""
    h = options.h

    def law(sig, z, r, p):  # type: ignore[no-untyped-def]
        KP, KD, _, _, int_e, delta = _gradient(sig, z, r, p, h)
        return tdc_torque(sig, r, p, KD, KP, p["KGE"] * delta), {"int_e": int_e}

    return build_family("ge", options, gains, law_fields=(integral_field(options.n),), law=law)


def build_age(options: BuildOptions, gains: Gains, name: str = "age") -> Controller:
    """Build the TDC with adaptive gradient estimator (15) with law ``options.adaptive``.

    ``velocity`` and ``observer`` of ``options`` choose the signal source
    (:mod:`symtdc.controllers.family`); ``name`` is the row's (``velocity-free``: eq. (21)).
    """
    h, n = options.h, options.n
    update = ADAPTIVE_LAWS[str(options.adaptive)]

    def law(sig, z, r, p):  # type: ignore[no-untyped-def]
        KP, KD, e, de, int_e, delta = _gradient(sig, z, r, p, h)
        S = de + p["KS"] * e
        delta_prev = ca.if_else(z["started"] > 0.5, z["Delta_prev"], delta)
        K = update(AdaptiveInputs(z["KGE"], S, delta, delta_prev, h), p)
        tau = tdc_torque(sig, r, p, KD, KP, K * delta)
        return tau, {"int_e": int_e, "KGE": K, "Delta_prev": delta, "started": ca.SX(1)}

    return build_family(
        name, options, gains, law=law, law_fields=(
            integral_field(n),
            Field("KGE", n, description="adaptive gradient gain K̂_GE,i (>= 0)"),
            Field("Delta_prev", n, description="Δ at the previous sample"),
            Field("started", 1, description="1 after the first step (Δ_prev valid)"),
        ),
        extra={"adaptive": options.adaptive},
    )  # fmt: skip


__all__ = [
    "ADAPTIVE_LAWS",
    "AGEGains",
    "AdaptiveInputs",
    "GEGains",
    "build_age",
    "build_ge",
    "plestan",
    "printed",
    "s_only",
]
