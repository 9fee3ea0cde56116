"""What the TDC family shares: the signal source, pole-placement gains, observer gains in p.

Every TDC-family law is::

    tau = tau_{t-L} - Mbar ddq_{t-L} + Mbar [ddq_d + K_D (dq_d - dq) + K_P (q_d - q)] + Mbar u

(eq. (6) with an extra term u), and differs only in u and in its own memory. The signals
(q, dq, ddq_{t-L}, tau_{t-L}) come from a *source*: measured (``velocity="measured"``,
:class:`~symtdc.controllers.tde.TDEFrontEnd`) or observed (``velocity="observer"``,
:class:`~symtdc.controllers.observer.ObserverFrontEnd`, which measures q only). Any law can
take either, so the observer's effect can be tested like for like.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, get_args

import casadi as ca
import numpy as np

from symtdc.controllers.base import Controller, Gains, make_controller
from symtdc.controllers.observer import ObserverFrontEnd, ObserverGains, ObserverOptions
from symtdc.controllers.options import BuildOptions
from symtdc.controllers.tde import TDEFrontEnd, TDESignals
from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.layout import Field, Layout

Velocity = Literal["measured", "observer"]
VELOCITIES: tuple[str, ...] = get_args(Velocity)

SX = ca.SX
Blocks = dict[str, ca.SX]
#: law(signals, z, r, p) -> (u or tau, next values of the law's own z fields)
CoreLaw = Callable[[TDESignals, Blocks, Blocks, Blocks], tuple[ca.SX, Blocks]]


@dataclass(frozen=True)
class MeasuredSource:
    """The measured front end with the source interface of the observer."""

    tde: TDEFrontEnd

    def z_fields(self) -> tuple[Field, ...]:
        return self.tde.z_fields()

    def y_fields(self) -> tuple[Field, ...]:
        return self.tde.y_fields()

    def signals(self, z: Blocks, y: Blocks, p: Blocks) -> TDESignals:
        return self.tde.signals(z, y)

    def update(self, z: Blocks, y: Blocks, tau: SX, p: Blocks) -> Blocks:
        return self.tde.update(z, y, tau)

    def describe(self) -> dict[str, object]:
        return {**self.tde.options(), "velocity": "measured"}


Source = MeasuredSource | ObserverFrontEnd


def make_source(options: BuildOptions) -> Source:
    """Signal source for a TDC-family law (module docstring), from resolved options."""
    n, h, d = options.n, options.h, options.delay_steps
    if options.velocity not in VELOCITIES:
        raise UnknownNameError(
            f"velocity: unknown {options.velocity!r}; expected one of {list(VELOCITIES)}"
        )
    if options.velocity == "measured":
        return MeasuredSource(TDEFrontEnd(n, h, d, options.measurement, options.warm_start))
    opts = options.observer if options.observer is not None else ObserverOptions()
    return ObserverFrontEnd.build(n, h, d, options.measurement, options.warm_start, opts)


@dataclass(frozen=True)
class ObservedGains(Gains):
    """A law's gains together with the observer's, packed one after the other in p.

    Parameters
    ----------
    law
        Gains of the control law.
    observer
        Gains of the observer (18).
    """

    law: Gains
    observer: ObserverGains

    def __post_init__(self) -> None:
        if self.law.n != self.observer.n:
            raise DimensionError(
                f"gains: the law's are for {self.law.n} joints, the observer's for "
                f"{self.observer.n}"
            )
        clash = set(self.law.layout().names) & set(self.observer.layout().names)
        if clash:
            raise ParameterError(f"gains: law and observer both name {sorted(clash)}")

    @classmethod
    def default(cls, n: int) -> Gains:  # pragma: no cover - subclasses made by observed()
        raise NotImplementedError("use observed(LawGains).default(n)")

    @property
    def n(self) -> int:
        return self.law.n

    def layout(self) -> Layout:
        return Layout(self.law.layout().fields + self.observer.layout().fields)

    def pack(self) -> np.ndarray:
        return np.concatenate([self.law.pack(), self.observer.pack()])

    def from_p(self, p: object) -> Gains:
        arr = np.asarray(p, dtype=float).ravel()
        lay = self.layout()
        if arr.size != lay.size:
            raise DimensionError(f"p: expected {lay.size} gains {list(lay.names)}, got {arr.size}")
        k = self.law.layout().size
        return type(self)(self.law.from_p(arr[:k]), self.observer.from_p(arr[k:]))  # type: ignore[arg-type]

    def replace(self, **changes: Any) -> Gains:
        law_names = set(self.law.layout().names)
        obs_names = set(self.observer.layout().names)
        unknown = sorted(set(changes) - law_names - obs_names)
        if unknown:
            raise UnknownNameError(
                f"unknown gain(s) {unknown}; expected one of {sorted(law_names | obs_names)}"
            )
        law = self.law.replace(**{k: x for k, x in changes.items() if k in law_names})
        obs = self.observer.replace(**{k: x for k, x in changes.items() if k in obs_names})
        return type(self)(law, obs)  # type: ignore[arg-type]

    def values(self) -> dict[str, Any]:
        return {**self.law.values(), **self.observer.values()}

    def units(self) -> dict[str, str]:
        return {**self.law.units(), **self.observer.units()}

    def as_dict(self) -> dict[str, Any]:
        return {**self.law.as_dict(), **self.observer.as_dict()}


@functools.cache
def observed(law_cls: type[Gains]) -> type[ObservedGains]:
    """The gains class of ``law_cls`` run on the observer (its ``default`` included).

    Cached: one class per law, so gains of one controller compare equal.
    """

    def default(cls: type[ObservedGains], n: int) -> ObservedGains:
        return cls(law_cls.default(n), ObserverGains.default(n))

    name = f"Observed{law_cls.__name__}"
    return dataclasses.dataclass(frozen=True)(
        type(
            name,
            (ObservedGains,),
            {"default": classmethod(default), "__doc__": f"{law_cls.__name__} plus ObserverGains."},
        )
    )


def pole_placement(p: Blocks) -> tuple[SX, SX]:
    """K_P = β K_S and K_D = K_S + β I per joint (docs/choices.md, "Gradient estimator and
    pole-placement gains")."""
    return p["beta"] * p["KS"], p["KS"] + p["beta"]


def tdc_torque(sig: TDESignals, r: Blocks, p: Blocks, KD: SX, KP: SX, u: SX) -> SX:
    """tau of eq. (6) plus Mbar u."""
    assert sig.dq is not None and sig.ddq_L is not None
    tde = sig.tau_L - p["Mbar"] * sig.ddq_L
    desired = r["ddqd"] + KD * (r["dqd"] - sig.dq) + KP * (r["qd"] - sig.q)
    return tde + p["Mbar"] * (desired + u)


def errors(sig: TDESignals, r: Blocks) -> tuple[SX, SX]:
    """e = q_d − q and ė = q̇_d − q̇ (q̇ measured or estimated)."""
    assert sig.dq is not None
    return r["qd"] - sig.q, r["dqd"] - sig.dq


def build_family(
    name: str,
    options: BuildOptions,
    gains: Gains,
    *,
    law_fields: tuple[Field, ...],
    law: CoreLaw,
    extra: dict[str, Any] | None = None,
) -> Controller:
    """Assemble a TDC-family controller from its torque law and its own memory.

    ``law(signals, z, r, p)`` returns tau and the next value of each of ``law_fields``;
    ``extra`` joins the controller's reported options.
    """
    source = make_source(options)
    wants_observer = options.velocity == "observer"
    if wants_observer != isinstance(gains, ObservedGains):
        need = "observer gains (ObservedGains)" if wants_observer else "no observer gains"
        raise ParameterError(
            f"{name}: velocity={options.velocity!r} needs {need}, got {type(gains).__name__}"
        )

    def step_law(z: Blocks, y: Blocks, r: Blocks, p: Blocks) -> tuple[SX, Blocks]:
        sig = source.signals(z, y, p)
        tau, z_law = law(sig, z, r, p)
        return tau, {**source.update(z, y, tau, p), **z_law}

    z_fields = source.z_fields() + law_fields
    opts = {**source.describe(), **(extra or {})}
    return make_controller(
        name, options.n, options.h, options.delay_steps, gains, z_fields, source.y_fields(),
        step_law, opts,
    )  # fmt: skip


__all__ = [
    "VELOCITIES",
    "MeasuredSource",
    "ObservedGains",
    "build_family",
    "errors",
    "make_source",
    "observed",
    "pole_placement",
    "tdc_torque",
]
