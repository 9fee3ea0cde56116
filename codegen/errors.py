"""Exceptions of the C generator.

Each subclasses the built-in a caller would expect, so ``except ValueError`` still
catches bad input and ``except FileNotFoundError`` a missing tool.
"""

from __future__ import annotations

from symtdc.errors import SymtdcInputError, ToolchainNotFoundError

__all__ = [
    "BuildError",
    "CodegenError",
    "TargetRunError",
    "ToolchainNotFoundError",
]


class CodegenError(SymtdcInputError):
    """A controller, option or name the generator cannot turn into C (bad input)."""


class BuildError(RuntimeError):
    """The compiler or linker rejected generated code; the message holds its output."""


class TargetRunError(RuntimeError):
    """A program built for the host or the emulated MCU failed or printed nonsense."""
