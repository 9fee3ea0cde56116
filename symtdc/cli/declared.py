"""The library's own options dataclasses as command options: declared once, on the field.

``model check`` samples a :class:`symtdc.models.checks.Box`, ``tde check`` a
:class:`symtdc.lemma2.Region`, ``lmi`` designs to a :class:`symtdc.lmi.design.DesignSpec`
at a :class:`symtdc.lmi.sampling.Sampling`, ``codegen`` exports with
:class:`symtdc.codegen.options.ExportOptions`: every field made with
:func:`symtdc.options.option` carries its flag, help, type and default, the parser gets
the option from it (:func:`symtdc.cli.args.add_options`) and :func:`build` makes the
dataclass from the parsed options. The dataclass validates itself; :func:`build` names
the option in its message (``--samples: expected a positive integer, got 0``). An option
that the command passes on as a plain argument takes the library's default
(:func:`default`, e.g. ``tune --generations`` from :class:`symtdc.tuning.TuneSpec`), and
the defaults of the paper's scenario come from :mod:`symtdc.defaults`.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
from collections.abc import Callable
from typing import Any, TypeVar

from symtdc.cli.args import read_options
from symtdc.errors import SymtdcInputError
from symtdc.options import default_of, flag_of, options_of

T = TypeVar("T")


def build(cls: type[T], args: argparse.Namespace, **given: Any) -> T:
    """``cls`` from the options of its fields in ``args``, ``given`` taking precedence;
    a validation error names the option (``samples: ...`` becomes ``--samples: ...``)."""
    try:
        return cls(**{**read_options(args, cls), **given})
    except SymtdcInputError as exc:
        text = str(exc)
        for f, _ in options_of(cls):
            if text.startswith(f"{f.name}:") and f.name not in given:
                raise type(exc)(flag_of(f) + text[len(f.name) :]) from None
        raise


def default(owner: Callable[..., Any], name: str) -> Any:
    """The default of field ``name`` of a dataclass, or of keyword ``name`` of a function:
    an option whose value the command hands to the library takes the library's default,
    not a copy of it."""
    if dataclasses.is_dataclass(owner):
        return default_of(next(f for f in dataclasses.fields(owner) if f.name == name))
    return inspect.signature(owner).parameters[name].default


def export_sensing_option(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--measurement`` without a default (None: the controller's export sensing, the
    ``measurement`` column of the controller table, filled in by the command), its help
    (``help``, or the field's with what the default is) naming each controller's."""
    from symtdc.controllers import CONTROLLERS

    rows = "; ".join(f"{name}: {row.measurement}" for name, row in CONTROLLERS.items())
    action = next(a for a in p._actions if a.dest == "measurement")
    text = help or f"{action.help}; default: the controller's export sensing, what " \
        "'symtdc codegen' exports"  # fmt: skip
    action.help, action.default = f"{text} ({rows})", None


__all__ = ["build", "default", "export_sensing_option"]
