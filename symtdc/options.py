"""Options declared once: a dataclass field carries its default, its help and its flag.

A field made with :func:`option` is an ordinary dataclass field whose metadata also says
how the command line spells it. The command line (``symtdc.cli.args``) builds its shared
options from these fields, and reads them back into the dataclass, so a default, a
choice list or a help text lives in one place: the field.

Nothing here imports argparse; the metadata is plain data.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

#: key of the :class:`Option` in a field's metadata
KEY = "symtdc.option"


@dataclass(frozen=True)
class Option:
    """How one dataclass field appears on the command line.

    Parameters
    ----------
    help
        One-line help; the default is appended by the help formatter.
    flag
        The option string; ``--`` plus the field name with ``_`` as ``-`` by default.
    choices
        Allowed values (a tuple, or a callable returning one, for tables filled later).
    kind
        ``"value"`` (one value, converted by ``type``), ``"switch"`` (``store_true``:
        the field becomes True), ``"inverse"`` (``store_true``: the field becomes False),
        ``"floats"`` (comma-separated numbers) or ``"sets"`` (repeatable
        ``NAME=VALUES``, parsed by :func:`symtdc.overrides.parse_sets`).
    type
        Converter of a ``"value"`` option (``str``, ``int``, ``float``).
    metavar
        Name of the value in the help.
    scenario
        Part of the loop a gains file records (``symtdc-gains/2``, :mod:`symtdc.scenario`):
        True for what the closed loop depends on, False for how a run is carried out
        (compilation, kept samples) and for the gains file itself.
    """

    help: str
    flag: str | None = None
    choices: tuple[Any, ...] | Callable[[], tuple[Any, ...]] | None = None
    kind: str = "value"
    type: Callable[[str], Any] = str
    metavar: str | None = None
    scenario: bool = True

    def choice_list(self) -> tuple[Any, ...] | None:
        """The allowed values, with a callable resolved."""
        return self.choices() if callable(self.choices) else self.choices


def option(
    default: Any = dataclasses.MISSING, *, factory: Any = dataclasses.MISSING, **spec: Any
) -> Any:
    """A dataclass field with a default (or ``factory``) and its :class:`Option`."""
    meta = {KEY: Option(**spec)}
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def flag_of(f: dataclasses.Field[Any]) -> str:
    """The option string of field ``f``."""
    opt: Option = f.metadata[KEY]
    return opt.flag or "--" + f.name.replace("_", "-")


def options_of(
    cls: type, skip: Sequence[str] = ()
) -> Iterator[tuple[dataclasses.Field[Any], Option]]:
    """The fields of dataclass ``cls`` that have an :class:`Option`, in declaration order."""
    for f in dataclasses.fields(cls):
        if KEY in f.metadata and f.name not in skip:
            yield f, f.metadata[KEY]


def default_of(f: dataclasses.Field[Any]) -> Any:
    """The default value of field ``f`` (calling its factory)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise TypeError(f"field {f.name!r} has no default")
