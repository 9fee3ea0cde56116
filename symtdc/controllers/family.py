"""What the TDC family shares: build options, signal source, pole-placement gains, torque.

Every controller builder of the table (:mod:`symtdc.controllers.table`) is
``build(options, gains) -> Controller`` with :class:`BuildOptions`. The table resolves
``velocity`` and ``adaptive`` against the controller's row and fills in the default gains
before it calls the builder, so a builder sees concrete values and never looks anything
up itself.

Every TDC-family law is::

    tau = tau_{t-L} - Mbar ddq_{t-L} + Mbar [ddq_d + K_D (dq_d - dq) + K_P (q_d - q)] + Mbar u

(eq. (6) with an extra term u), and differs only in u and in its own memory. The signals
(q, dq, ddq_{t-L}, tau_{t-L}) come from a *source*: measured (``velocity="measured"``,
:class:`~symtdc.controllers.base.TDEFrontEnd`) or observed (``velocity="observer"``,
:class:`~symtdc.controllers.observer.ObserverFrontEnd`, which measures q only). Any law can
take either, so the observer's effect can be tested like for like.

The adaptive-gain sliding-mode TDC of ref. [9], the gradient-estimator TDC (13) and the
adaptive one (14)–(15) all take M̄, K_S and β (:class:`PolePlacementGains`), plus their
own gains, with K_P = β K_S, K_D = K_S + β I: our reading of eqs. (9)–(15)
(docs/choices.md, "Gradient estimator and pole-placement gains").
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, get_args

import casadi as ca

from symtdc import _validate as v
from symtdc import defaults
from symtdc.controllers.base import (
    MEASUREMENTS,
    Blocks,
    Controller,
    Gains,
    Measurement,
    TDEFrontEnd,
    TDESignals,
    Vector,
    gain,
    make_controller,
)
from symtdc.controllers.observer import ObserverFrontEnd, ObserverGains, ObserverOptions
from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.layout import Field

Velocity = Literal["measured", "observer"]
VELOCITIES: tuple[str, ...] = get_args(Velocity)

SX = ca.SX
#: law(signals, z, r, p) -> (u or tau, next values of the law's own z fields)
CoreLaw = Callable[[TDESignals, Blocks, Blocks, Blocks], tuple[ca.SX, Blocks]]


@dataclass(frozen=True)
class BuildOptions:
    """Structural choices a controller is built with (its gains are separate).

    Parameters
    ----------
    n
        Number of joints.
    h
        Sample time (s), > 0.
    measurement
        ``"ideal"`` or ``"difference"``, see :mod:`symtdc.controllers.base`.
    delay_steps
        d in L = d h, >= 1.
    warm_start
        Fill the measurement history from the first measurement
        (:mod:`symtdc.controllers.base`).
    velocity
        ``"measured"`` or ``"observer"``; ``None`` takes the row's default (its first
        allowed source, :class:`~symtdc.controllers.table.ControllerSpec`).
    observer
        Observer options when the velocity comes from the observer.
    adaptive
        Name of the adaptive law; ``None`` takes the row's default (its first law), and
        controllers without one take ``None`` only.
    model
        Name of the nominal model for a law that uses one (``pd-gravity``'s G(q));
        ``None``: ``"printed"`` for n = 2, ``"lagrange"`` otherwise. Its nominal
        parameters are :meth:`symtdc.params.ArmParams.default` (docs/controllers.md).
    """

    n: int = defaults.LINKS
    h: float = defaults.H
    measurement: Measurement = "ideal"
    delay_steps: int = 1
    warm_start: bool = True
    velocity: str | None = None
    observer: ObserverOptions | None = None
    adaptive: str | None = None
    model: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ParameterError(f"n: expected >= 1 joints, got {self.n!r}")
        object.__setattr__(self, "h", v.scalar("h", self.h, sign="positive"))
        object.__setattr__(self, "delay_steps", v.positive_int("delay_steps", self.delay_steps))
        if self.measurement not in MEASUREMENTS:
            raise UnknownNameError(
                f"measurement: unknown {self.measurement!r}; expected one of {list(MEASUREMENTS)}"
            )
        if self.observer is not None and not isinstance(self.observer, ObserverOptions):
            raise ParameterError(
                f"observer: expected ObserverOptions, got {type(self.observer).__name__}"
            )

    @property
    def nominal_model(self) -> str:
        """The model name a model-based law uses (``model`` or its default)."""
        if self.model is not None:
            return self.model
        return "printed" if self.n == 2 else "lagrange"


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

    Mbar: Vector = gain("diagonal of Mbar (kg m^2)", "kg m^2")
    KS: Vector = gain("diagonal of K_S (1/s)", "1/s")
    beta: float = gain("beta (1/s); K_P = beta K_S, K_D = K_S + beta", "1/s", "> 0")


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

    def _fields(self) -> list[tuple[dataclasses.Field[Any], Any]]:
        return self.law._fields() + self.observer._fields()

    def _replaced(self, changes: dict[str, Any]) -> Gains:
        law_names = set(self.law.values())
        law = self.law.replace(**{k: x for k, x in changes.items() if k in law_names})
        obs = self.observer.replace(**{k: x for k, x in changes.items() if k not in law_names})
        return type(self)(law, obs)  # type: ignore[arg-type]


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
    ``extra`` joins the controller's reported options. The signal source (module
    docstring) is the one ``options.velocity`` names, as the table resolved it.
    """
    n, h, d, warm = options.n, options.h, options.delay_steps, options.warm_start
    wants_observer = options.velocity == "observer"
    source: TDEFrontEnd | ObserverFrontEnd
    if wants_observer:
        observer = options.observer if options.observer is not None else ObserverOptions()
        source = ObserverFrontEnd.build(n, h, d, options.measurement, warm, observer)
    else:
        source = TDEFrontEnd(n, h, d, options.measurement, warm)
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
    "PROPOSED",
    "VELOCITIES",
    "BuildOptions",
    "ObservedGains",
    "PolePlacementGains",
    "build_family",
    "errors",
    "observed",
    "pole_placement",
    "tdc_torque",
]
