"""symtdc: time-delay control of robot manipulators with CasADi.

The names most sessions need are re-exported here::

    import symtdc
    result = symtdc.simulate(symtdc.build_tdc(), symtdc.build_model("printed"))

They are loaded on first use (PEP 562), so ``import symtdc`` and the command line's
start-up import only what they use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: exported name -> the module that defines it
_EXPORTS = {
    "ArmParams": "symtdc.params",
    "Controller": "symtdc.controllers",
    "DimensionError": "symtdc.errors",
    "DivergenceError": "symtdc.errors",
    "Experiment": "symtdc.experiment",
    "IntegratorOptions": "symtdc.simulation",
    "ParameterError": "symtdc.errors",
    "Reference": "symtdc.reference",
    "RobotModel": "symtdc.models",
    "SimSettings": "symtdc.simulation",
    "SimulationResult": "symtdc.simulation",
    "SymtdcInputError": "symtdc.errors",
    "TDCGains": "symtdc.controllers",
    "UnknownNameError": "symtdc.errors",
    "build_controller": "symtdc.controllers",
    "build_model": "symtdc.models",
    "build_tdc": "symtdc.controllers",
    "simulate": "symtdc.simulation",
}

__all__ = [
    "ArmParams",
    "Controller",
    "DimensionError",
    "DivergenceError",
    "Experiment",
    "IntegratorOptions",
    "ParameterError",
    "Reference",
    "RobotModel",
    "SimSettings",
    "SimulationResult",
    "SymtdcInputError",
    "TDCGains",
    "UnknownNameError",
    "__version__",
    "build_controller",
    "build_model",
    "build_tdc",
    "simulate",
]

if TYPE_CHECKING:
    from symtdc.controllers import Controller, TDCGains, build_controller, build_tdc
    from symtdc.errors import (
        DimensionError,
        DivergenceError,
        ParameterError,
        SymtdcInputError,
        UnknownNameError,
    )
    from symtdc.experiment import Experiment
    from symtdc.models import RobotModel, build_model
    from symtdc.params import ArmParams
    from symtdc.reference import Reference
    from symtdc.simulation import IntegratorOptions, SimSettings, SimulationResult, simulate


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'symtdc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # found directly next time
    return value


def __dir__() -> list[str]:
    return __all__
