"""Domain exceptions.

Each subclasses the built-in exception a caller would expect, so ``except
ValueError`` still catches bad input while ``except SymtdcInputError`` catches only
ours.
"""

from __future__ import annotations

from typing import Any


class SymtdcInputError(ValueError):
    """Bad input detected before any heavy work (CLI exit code 2)."""


class DimensionError(SymtdcInputError):
    """An argument has the wrong shape or length."""


class ParameterError(SymtdcInputError):
    """A parameter or gain has an invalid value (sign, definiteness, finiteness)."""


class UnknownNameError(SymtdcInputError, KeyError):
    """An unknown controller, model, integrator or parameter name."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ToolchainNotFoundError(FileNotFoundError):
    """A compiler, binutils program, library or emulator is missing.

    The message names the Debian package that provides it.
    """


class UnsupportedOperationError(NotImplementedError):
    """A CasADi Function that a rule table cannot replay (:mod:`symtdc.instructions`): not
    SX, or an operation without a rule."""


class _Stopped:
    """A run that stopped early: ``time`` (s) and the partial ``result`` beside the message."""

    def __init__(self, message: str, time: float, result: Any) -> None:
        super().__init__(message)
        self.time = time
        self.result = result


class DivergenceError(_Stopped, RuntimeError):
    """A closed-loop run went non-finite or exploded.

    Parameters
    ----------
    message
        What happened.
    time
        Simulation time (s) of the first bad sample.
    result
        The partial :class:`~symtdc.simulation.result.SimulationResult`, up to but
        excluding the first bad sample.
    """


class RunInterrupted(_Stopped, KeyboardInterrupt):
    """A closed-loop run stopped by Ctrl-C (SIGINT) between two chunks.

    A :class:`KeyboardInterrupt`, so that code which does not know it still stops.

    Parameters
    ----------
    message
        What happened.
    time
        Simulation time (s) reached: the samples before it were run.
    result
        The partial :class:`~symtdc.simulation.result.SimulationResult`, every sample run.
    """
