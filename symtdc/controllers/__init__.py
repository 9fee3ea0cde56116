"""Controllers that obey the contract ``step(z, y, r, p) -> (tau, z_next)``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from symtdc.controllers.base import SENSOR_SIGNALS, Controller, Gains, make_controller
from symtdc.controllers.tdc import TDCGains, build_tdc
from symtdc.controllers.tde import MEASUREMENTS, Measurement, TDEFrontEnd
from symtdc.errors import UnknownNameError

#: name -> (builder, gains class). A builder takes n, h, gains, measurement, delay_steps.
REGISTRY: dict[str, tuple[Callable[..., Controller], type[Gains]]] = {
    "tdc": (build_tdc, TDCGains),
}
CONTROLLER_NAMES: tuple[str, ...] = tuple(REGISTRY)


def gains_class(name: str) -> type[Gains]:
    """Gain dataclass of controller ``name``."""
    return _entry(name)[1]


def build_controller(name: str, **kwargs: Any) -> Controller:
    """Build a registered controller by name; keyword arguments go to its builder."""
    return _entry(name)[0](**kwargs)


def _entry(name: str) -> tuple[Callable[..., Controller], type[Gains]]:
    if name not in REGISTRY:
        raise UnknownNameError(
            f"controller: unknown name {name!r}; expected one of {list(CONTROLLER_NAMES)}"
        )
    return REGISTRY[name]


__all__ = [
    "CONTROLLER_NAMES",
    "MEASUREMENTS",
    "SENSOR_SIGNALS",
    "Controller",
    "Gains",
    "Measurement",
    "TDCGains",
    "TDEFrontEnd",
    "build_controller",
    "build_tdc",
    "gains_class",
    "make_controller",
]
