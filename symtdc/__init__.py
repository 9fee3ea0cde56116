"""symtdc: time-delay control of robot manipulators with CasADi."""

from symtdc.params import ArmParams

__version__ = "0.1.0"

__all__ = ["ArmParams", "__version__"]
