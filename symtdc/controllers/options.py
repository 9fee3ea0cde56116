"""What every controller builder is given: one frozen bundle of structural choices.

A builder of the controller table (:mod:`symtdc.controllers.table`) is
``build(options, gains) -> Controller``. The table resolves ``velocity`` and ``adaptive``
against the controller's row and fills in the default gains before it calls the builder,
so a builder sees concrete values and never looks anything up itself.
"""

from __future__ import annotations

from dataclasses import dataclass

from symtdc import _validate as v
from symtdc import defaults
from symtdc.controllers.observer import ObserverOptions
from symtdc.controllers.tde import MEASUREMENTS, Measurement
from symtdc.errors import ParameterError, UnknownNameError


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
        ``"ideal"`` or ``"difference"``, see :mod:`symtdc.controllers.tde`.
    delay_steps
        d in L = d h, >= 1.
    warm_start
        Fill the measurement history from the first measurement
        (:mod:`symtdc.controllers.tde`).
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


__all__ = ["BuildOptions"]
