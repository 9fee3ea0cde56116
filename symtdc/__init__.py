"""symtdc: time-delay control of robot manipulators with CasADi.

The names most sessions need are re-exported here::

    import symtdc
    result = symtdc.simulate(symtdc.build_tdc(), symtdc.build_model("printed"))
"""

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

__version__ = "0.1.0"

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
