"""The velocity and acceleration observer, eq. (18), with −L2 e_x1 for −L2 e_x2.

Our readings of (18) are argued in docs/choices.md, "The observer".

With x1 = q and x2 = q̇ − T q (eq. (17)), and e_x1 = x̂1 − x1 (eq. (19))::

    x̂̇1 = T x̂1 + x̂2 − L1 e_x1 + v1
    x̂̇2 = F − T x̂2 − T² x̂1 − L2 e_x1 + v2 + χ sign(v1)
    v1 = −k1 sign(e_x1),   v2 = k2 v1 + k3 |v1|^γ sign(v1)

Eq. (18) prints −L2 e_x2; e_x2 needs the unmeasured velocity, and the error dynamics (20)
and A of (22) have L2 acting on e_x1, so L2 e_x1 is used.

Estimates. The velocity estimate is q̇̂ = x̂2 + T x̂1 (``estimate="state"``, the default),
or x̂̇1 as eq. (21) writes it (``"derivative"``). The acceleration estimate is the mean
rate of q̇̂ over the last sample interval, (q̇̂_k − q̇̂_{k−1}) / h under the torque
τ_{k−1} applied over it: the observer's counterpart of the ``ideal`` reading
``ddq_prev``, paired with τ_{k−1} in the same way. (``"derivative"`` uses x̂̇2 alone, as
Remark 2 reads it.)

F, selectable (docs/choices.md, "The observer"):

``paper``
    F = q̈_{t−L}: the delayed acceleration as the time delay estimate sees it at t_k (the
    front end's ``ideal`` reading or the second difference of q), held over the interval.
    It does not depend on x̂2.
``tde``
    F = q̈_{t−L} + M̄⁻¹ (τ_k − τ_{t−L}): the TDE prediction of the acceleration under the
    torque τ_k that is about to be applied. It does not depend on x̂2.
``model``
    F = M(q)⁻¹ (τ_k − C(q, q̇̂) q̇̂ − G(q) − f(q̇̂)) with q̇̂ = x̂2 + T q: the symbolic model at
    the measured position and the estimated velocity, with nominal parameters.

Discretization. After τ_k is computed at sample k, the observer is propagated over
[t_k, t_{k+1}) by ``substeps`` explicit Euler steps, with q_k and τ_k held (ZOH), and
stored in z; the estimate used at sample k is therefore the one propagated from sample
k − 1. No step needs the measurement it is computing with, so the step stays explicit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import casadi as ca

from symtdc import _validate as v
from symtdc.controllers.base import Gains, Measurement, TDEFrontEnd, TDESignals, Vector, _cols, gain
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.layout import Field
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams

FVariant = Literal["paper", "tde", "model"]
F_VARIANTS: tuple[str, ...] = get_args(FVariant)
Estimate = Literal["state", "derivative"]
ESTIMATES: tuple[str, ...] = get_args(Estimate)


@dataclass(frozen=True)
class ObserverGains(Gains):
    """Gains of the observer (18), diagonals given by their entries.

    Parameters
    ----------
    T
        t_i > 0 of the change of variable x2 = q̇ − T q.
    L1, L2
        Output-injection gains, > 0.
    chi
        χ, the diagonal gain of χ sign(v1), >= 0.
    k1, k2, k3
        Switching gains of v1 and v2, >= 0 (the paper asks > 0; 0 switches a term off).
    gamma
        Exponent γ of v2, 0 < γ < 1.
    """

    T: Vector = gain("diagonal of T (1/s)", "1/s")
    L1: Vector = gain("diagonal of L1 (1/s)", "1/s")
    L2: Vector = gain("diagonal of L2 (1/s^2)", "1/s^2")
    chi: Vector = gain("diagonal of chi (rad/s^2)", "rad/s^2", "diagonal >= 0")
    k1: float = gain("k1 of v1 = -k1 sign(e_x1) (rad/s)", "rad/s", ">= 0", default=1e-4)
    k2: float = gain("k2 of v2 (1/s)", "1/s", ">= 0", default=1.0)
    k3: float = gain("k3 of v2", "rad^(1-gamma) s^(gamma-2)", ">= 0", default=3.0)
    gamma: float = gain("exponent gamma of v2, in (0, 1)", "1", None, default=0.5)

    def __post_init__(self) -> None:
        super().__post_init__()
        gamma = v.scalar("gamma", self.gamma)
        if not 0.0 < gamma < 1.0:
            raise ParameterError(f"gamma: must satisfy 0 < gamma < 1, got {gamma}")
        object.__setattr__(self, "gamma", gamma)

    @classmethod
    def paper(cls) -> ObserverGains:
        """Section 5: T = diag{0.01, 0.1}, L1 = I, L2 = 0.001 I, χ = 1e-4 I, k1 = 1e-4,
        k2 = 1, k3 = 3, γ = 0.5."""
        return cls(
            T=(0.01, 0.1), L1=(1.0, 1.0), L2=(1e-3, 1e-3), chi=(1e-4, 1e-4),
            k1=1e-4, k2=1.0, k3=3.0, gamma=0.5,
        )  # fmt: skip


@dataclass(frozen=True)
class ObserverOptions:
    """Structural choices of the observer (module docstring).

    Parameters
    ----------
    F
        ``"paper"``, ``"tde"`` or ``"model"``.
    substeps
        Explicit Euler steps per sample, >= 1.
    estimate
        ``"state"`` (q̇̂ = x̂2 + T x̂1) or ``"derivative"`` (q̇̂ = x̂̇1, q̈̂ = x̂̇2).
    model
        Model name for ``F="model"`` (``"printed"`` or ``"lagrange"``).
    """

    F: FVariant = "paper"
    substeps: int = 1
    estimate: Estimate = "state"
    model: str = "printed"

    def __post_init__(self) -> None:
        for label, value, allowed in (
            ("observer F", self.F, F_VARIANTS),
            ("observer estimate", self.estimate, ESTIMATES),
        ):
            if value not in allowed:
                raise UnknownNameError(
                    f"{label}: unknown {value!r}; expected one of {list(allowed)}"
                )
        object.__setattr__(self, "substeps", v.positive_int("observer substeps", self.substeps))

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view."""
        d: dict[str, object] = {"F": self.F, "substeps": self.substeps, "estimate": self.estimate}
        if self.F == "model":
            d["model"] = self.model
        return d


def switching_terms(e_x1: ca.SX, p: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX, ca.SX]:
    """v1, v2 and χ sign(v1) of eq. (18)."""
    v1 = -p["k1"] * ca.sign(e_x1)
    v2 = p["k2"] * v1 + p["k3"] * ca.fabs(v1) ** p["gamma"] * ca.sign(v1)
    return v1, v2, p["chi"] * ca.sign(v1)


def observer_rhs(
    x1h: ca.SX, x2h: ca.SX, q: ca.SX, F: ca.SX, p: dict[str, ca.SX]
) -> tuple[ca.SX, ca.SX]:
    """Right-hand side (x̂̇1, x̂̇2) of eq. (18) with −L2 e_x1, given the value of F."""
    e = x1h - q
    v1, v2, chi_term = switching_terms(e, p)
    T = p["T"]
    d1 = T * x1h + x2h - p["L1"] * e + v1
    d2 = F - T * x2h - T * T * x1h - p["L2"] * e + v2 + chi_term
    return d1, d2


@dataclass(frozen=True)
class ObserverFrontEnd:
    """Observer-based signal source for the TDC family: measures q only.

    It gives a TDC law the same signals as :class:`~symtdc.controllers.base.TDEFrontEnd`
    (q, q̇, q̈_{t−L}, τ_{t−L}), but q̇ and q̈_{t−L} are the observer's estimates. The
    front end ``tde`` supplies the torque history and, for F = ``paper`` or ``tde``,
    the delayed acceleration reading F is built from.

    Parameters
    ----------
    tde
        Measurement front end; built with ``velocity=False``.
    options
        Observer options.
    model
        Model for ``F="model"``, with nominal parameters ``params``.
    params
        Nominal arm parameters of the model inside F (baked into the Function).
    """

    tde: TDEFrontEnd
    options: ObserverOptions
    model: RobotModel | None = None
    params: ArmParams | None = None

    def __post_init__(self) -> None:
        if self.options.F == "model" and (self.model is None or self.params is None):
            raise ParameterError("observer F='model' needs a model and nominal parameters")

    @classmethod
    def build(
        cls,
        n: int,
        h: float,
        delay_steps: int,
        measurement: Measurement,
        warm_start: bool,
        options: ObserverOptions,
    ) -> ObserverFrontEnd:
        """Front end for n joints; F = ``model`` uses the paper's arm as nominal model."""
        needs_acc = options.F != "model"
        tde = TDEFrontEnd(
            n, h, delay_steps, measurement, warm_start, velocity=False, acceleration=needs_acc
        )
        model = params = None
        if options.F == "model":
            from symtdc.models import build_model

            model = build_model(options.model, n)
            params = ArmParams.default(n)
        return cls(tde, options, model, params)

    def z_fields(self) -> tuple[Field, ...]:
        """Front-end memory plus x̂1, x̂2, the acceleration estimate and its history."""
        n, d = self.tde.n, self.tde.delay_steps
        fields = [
            *self.tde.z_fields(),
            Field("xh1", n, description="observer state x̂1, estimate of q at t_k (rad)"),
            Field("xh2", n, description="observer state x̂2, estimate of q̇ − T q (rad/s)"),
            Field("ddqh", n, description="acceleration estimate over the last interval"),
        ]
        if d > 1:
            fields.append(Field("ddqh_hist", n, d - 1, "past acceleration estimates"))
        if "primed" not in {f.name for f in fields}:
            fields.append(Field("primed", 1, description="1 once the observer is initialised"))
        return tuple(fields)

    def y_fields(self) -> tuple[Field, ...]:
        """Measurements: q, and ``ddq_prev`` for F = paper/tde with ``ideal``."""
        return self.tde.y_fields()

    def _state(
        self, z: dict[str, ca.SX], y: dict[str, ca.SX], p: dict[str, ca.SX]
    ) -> tuple[ca.SX, ca.SX]:
        """Observer state at t_k; on the first step x̂1 = q_0, x̂2 = −T q_0 (so q̇̂ = 0)."""
        return (
            ca.if_else(z["primed"] > 0.5, z["xh1"], y["q"]),
            ca.if_else(z["primed"] > 0.5, z["xh2"], -p["T"] * y["q"]),
        )

    def signals(self, z: dict[str, ca.SX], y: dict[str, ca.SX], p: dict[str, ca.SX]) -> TDESignals:
        """q, q̇̂, q̈̂_{t−L} and τ_{t−L} at sample k."""
        x1h, x2h = self._state(z, y, p)
        d = self.tde.delay_steps
        base = self.tde.signals(z, y)
        if self.options.estimate == "state":
            dqh = x2h + p["T"] * x1h
        else:
            dqh = observer_rhs(x1h, x2h, y["q"], 0 * x1h, p)[0]
        ddqh_now = ca.if_else(z["primed"] > 0.5, z["ddqh"], 0 * y["q"])
        readings = [ddqh_now, *_cols(z.get("ddqh_hist"), d - 1)]
        return TDESignals(y["q"], dqh, readings[d - 1], base.tau_L)

    def _F(
        self, x1h: ca.SX, x2h: ca.SX, q: ca.SX, tau: ca.SX, base: TDESignals, p: dict[str, ca.SX]
    ) -> ca.SX:
        if self.options.F == "paper":
            return base.ddq_L
        if self.options.F == "tde":
            return base.ddq_L + (tau - base.tau_L) / p["Mbar"]
        assert self.model is not None and self.params is not None
        dqh = x2h + p["T"] * q
        theta = ca.DM(self.params.pack())
        return self.model.fd(q, dqh, tau, theta)

    def update(
        self, z: dict[str, ca.SX], y: dict[str, ca.SX], tau: ca.SX, p: dict[str, ca.SX]
    ) -> dict[str, ca.SX]:
        """Next z: front-end memory, and the observer propagated over [t_k, t_{k+1})."""
        h, m, d = self.tde.h, self.options.substeps, self.tde.delay_steps
        base = self.tde.signals(z, y)
        x1h, x2h = self._state(z, y, p)
        q = y["q"]
        T = p["T"]
        dt = h / m
        rate = []
        for _ in range(m):
            F = self._F(x1h, x2h, q, tau, base, p)
            d1, d2 = observer_rhs(x1h, x2h, q, F, p)
            rate.append(d2 if self.options.estimate == "derivative" else d2 + T * d1)
            x1h, x2h = x1h + dt * d1, x2h + dt * d2
        ddqh = sum(rate[1:], rate[0]) / m  # mean rate of the velocity estimate
        out = dict(self.tde.update(z, y, tau))
        out.update(xh1=x1h, xh2=x2h, ddqh=ddqh, primed=ca.SX(1))
        if d > 1:
            prev = ca.if_else(z["primed"] > 0.5, z["ddqh"], 0 * q)
            out["ddqh_hist"] = ca.horzcat(prev, *_cols(z["ddqh_hist"], d - 1)[: d - 2])
        return out

    def describe(self) -> dict[str, object]:
        """Structural choices, for reports."""
        return {**self.tde.describe(), "velocity": "observer", "observer": self.options.as_dict()}


__all__ = [
    "ESTIMATES",
    "F_VARIANTS",
    "ObserverFrontEnd",
    "ObserverGains",
    "ObserverOptions",
    "observer_rhs",
    "switching_terms",
]
