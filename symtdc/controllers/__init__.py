"""Controllers that obey the contract ``step(z, y, r, p) -> (tau, z_next)``.

The controller table (:mod:`symtdc.controllers.table`) declares every controller once;
:func:`build_controller` builds one by name.
"""

from __future__ import annotations

from typing import Any

from symtdc.controllers.age import ADAPTIVE_LAWS, AGEGains, GEGains
from symtdc.controllers.agsm import AGSM_LAWS, AGSMGains
from symtdc.controllers.base import (
    MEASUREMENTS,
    SENSOR_SIGNALS,
    Controller,
    Gains,
    Measurement,
    TDEFrontEnd,
    make_controller,
)
from symtdc.controllers.family import VELOCITIES, BuildOptions, ObservedGains, observed
from symtdc.controllers.observer import (
    ESTIMATES,
    F_VARIANTS,
    ObserverFrontEnd,
    ObserverGains,
    ObserverOptions,
)
from symtdc.controllers.pd_gravity import PDGravityGains
from symtdc.controllers.table import (
    CONTROLLER_NAMES,
    CONTROLLERS,
    ControllerSpec,
    build_controller,
    controller_spec,
    default_gains,
    gains_class,
)
from symtdc.controllers.tdc import TDCGains


def build_tdc(gains: Gains | None = None, **options: Any) -> Controller:
    """Conventional TDC, eq. (6): ``build_controller("tdc", gains=gains, **options)``.

    ``options`` are fields of :class:`BuildOptions` (``n``, ``h``, ``measurement``,
    ``delay_steps``, ...).
    """
    return build_controller("tdc", gains=gains, **options)


__all__ = [
    "ADAPTIVE_LAWS",
    "AGSM_LAWS",
    "CONTROLLERS",
    "CONTROLLER_NAMES",
    "ESTIMATES",
    "F_VARIANTS",
    "MEASUREMENTS",
    "SENSOR_SIGNALS",
    "VELOCITIES",
    "AGEGains",
    "AGSMGains",
    "BuildOptions",
    "Controller",
    "ControllerSpec",
    "GEGains",
    "Gains",
    "Measurement",
    "ObservedGains",
    "ObserverFrontEnd",
    "ObserverGains",
    "ObserverOptions",
    "PDGravityGains",
    "TDCGains",
    "TDEFrontEnd",
    "build_controller",
    "build_tdc",
    "controller_spec",
    "default_gains",
    "gains_class",
    "make_controller",
    "observed",
]
