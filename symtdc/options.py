"""Options declared once, and overrides by name: how a field is set from the command line.

A field made with :func:`option` is an ordinary dataclass field whose metadata also says
how the command line spells it. The command line (``symtdc.cli.args``) builds its shared
options from these fields, and reads them back into the dataclass, so a default, a
choice list or a help text lives in one place: the field. Nothing here imports argparse;
the metadata is plain data.

An override by name (``KP=100,100`` from ``--set``, ``KP_2`` in a sweep) is read by
:func:`parse_sets` and applied by :func:`apply_overrides`, the one applier of ``symtdc
simulate`` and ``sweep`` (gains and arm parameters) and ``symtdc lmi`` (observer gains
alone). Names are the paper's symbols (docs/conventions.md): a gain of the controller, an
arm parameter of :class:`symtdc.params.ArmParams`, or, where the caller allows it, a
per-joint entry ``NAME_i`` (1-based) and extra names the caller handles itself (``q0``,
``payload`` ...).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from symtdc.errors import ParameterError, UnknownNameError
from symtdc.params import ArmParams

if TYPE_CHECKING:
    from symtdc.controllers.base import Gains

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
        ``NAME=VALUES``, parsed by :func:`parse_sets`).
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


def options_of(cls: type) -> Iterator[tuple[dataclasses.Field[Any], Option]]:
    """The fields of dataclass ``cls`` that have an :class:`Option`, in declaration order."""
    for f in dataclasses.fields(cls):
        if KEY in f.metadata:
            yield f, f.metadata[KEY]


def default_of(f: dataclasses.Field[Any]) -> Any:
    """The default value of field ``f`` (calling its factory)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise TypeError(f"field {f.name!r} has no default")


#: the arm parameters by name, from the dataclass (``m, l, lc, I, g, Fc, Fv``)
ARM_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ArmParams))
#: arm parameters with one value for the whole arm
ARM_SCALARS: frozenset[str] = frozenset({"g"})


def parse_sets(texts: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """Parse repeated ``--set NAME=V1,V2,...`` arguments.

    Raises
    ------
    ParameterError
        For a text without ``=``, an empty name, a value that is not a number, or a name
        given twice.
    """
    out: dict[str, tuple[float, ...]] = {}
    for text in texts:
        name, _, rhs = text.partition("=")
        name = name.strip()
        if "=" not in text or not name or not rhs.strip():
            raise ParameterError(f"--set: expected NAME=VALUES such as KP=100,100, got {text!r}")
        try:
            values = tuple(float(x) for x in rhs.split(","))
        except ValueError:
            raise ParameterError(
                f"--set {name}: values must be comma-separated numbers, got {rhs!r}"
            ) from None
        if name in out:
            raise ParameterError(f"--set {name}: given twice ({out[name]} and {values})")
        out[name] = values
    return out


def split_joint(name: str) -> tuple[str, int | None]:
    """``KP_2`` -> (``KP``, 1); a name without a numeric suffix -> (name, None)."""
    head, _, tail = name.rpartition("_")
    if head and tail.isdigit():
        return head, int(tail) - 1
    return name, None


@dataclass(frozen=True)
class Applied:
    """What :func:`apply_overrides` made of the overrides."""

    gains: Gains | None
    #: ArmParams, or the UrdfParams of a URDF model
    params: Any
    #: values of the caller's extra names, as given
    extra: dict[str, Any] = field(default_factory=dict)


def apply_overrides(
    changes: Mapping[str, Any],
    *,
    gains: Gains | None = None,
    params: Any = None,
    extra_names: Sequence[str] = (),
    per_joint: bool = False,
    broadcast: bool = False,
    label: str = "--set",
    owner: str = "",
) -> Applied:
    """Apply overrides by name to gains and arm parameters.

    Parameters
    ----------
    changes
        ``{name: values}``; values are a number or a sequence of numbers.
    gains, params
        What may be overridden; ``None`` leaves that kind of name unknown. ``params`` is
        an :class:`~symtdc.params.ArmParams` or a URDF model's
        :class:`~symtdc.models.urdf.params.UrdfParams`; its ``sizes()`` name its fields.
    extra_names
        Further names the caller handles; their values come back in ``extra``.
    per_joint
        Accept ``NAME_i`` for one joint's entry (sweeps).
    broadcast
        A single value for a per-joint name applies to every joint (sweeps); otherwise
        a per-joint name takes exactly n values (``--set``).
    label, owner
        How messages name the source (``--set``, ``sweep``) and the controller.

    Raises
    ------
    UnknownNameError
        For a name that is none of the above.
    ParameterError
        For a wrong number of values, or a per-joint entry of a scalar or out of range.
    """
    gain_sizes = {f.name: f.size for f in gains.layout().fields} if gains is not None else {}
    gain_names = tuple(gain_sizes)
    sizes: dict[str, int | None] = params.sizes() if params is not None else {}
    arm_names = tuple(sizes)
    g_now = gains.values() if gains is not None else {}
    g_new: dict[str, Any] = {}
    a_new: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    known = (*gain_names, *arm_names, *extra_names)
    for name, value in changes.items():
        base, index = split_joint(name) if per_joint else (name, None)
        if base not in known:  # e.g. a gain whose symbol ends in _digit
            base, index = name, None
        if base not in known:
            raise UnknownNameError(
                _unknown(label, name, gain_names, arm_names, extra_names, owner, per_joint)
            )
        if base in extra_names:
            extra[name] = value
            continue
        if base in gain_names:
            new, now, size = g_new, g_now[base], gain_sizes[base]
            scalar = not isinstance(now, tuple)
        else:
            new, now, size = a_new, getattr(params, base), sizes[base] or 1
            scalar = sizes[base] is None
        new[base] = _values(label, name, value, new.get(base, now), index, size, scalar, broadcast)
    new_gains = gains.replace(**g_new) if (gains is not None and g_new) else gains
    new_params = params.replace(**a_new) if (params is not None and a_new) else params
    return Applied(new_gains, new_params, extra)


def _values(
    label: str,
    name: str,
    value: Any,
    current: Any,
    index: int | None,
    size: int,
    scalar: bool,
    broadcast: bool,
) -> Any:
    """The new value of one field: a float for a scalar, a tuple of ``size`` otherwise."""
    if index is not None:
        if scalar:
            raise ParameterError(
                f"{label}: {name.rpartition('_')[0]!r} has no per-joint entries, got {name!r}"
            )
        if not 0 <= index < size:
            raise ParameterError(f"{label}: {name!r} names joint {index + 1}, the arm has {size}")
        vec = list(current)
        vec[index] = float(value)
        return tuple(vec)
    vals = tuple(float(x) for x in np.atleast_1d(value))
    if broadcast and len(vals) == 1 and not scalar:
        vals = vals * size
    want = 1 if scalar else size
    if len(vals) != want:
        what = "one value" if want == 1 else f"{want} values (one per joint)"
        raise ParameterError(f"{label} {name}: expected {what}, got {len(vals)}")
    return vals[0] if scalar else vals


def _unknown(
    label: str,
    name: str,
    gain_names: Sequence[str],
    arm_names: Sequence[str],
    extra_names: Sequence[str],
    owner: str,
    per_joint: bool,
) -> str:
    if not arm_names and not extra_names:
        return f"{label}: unknown observer gain {name!r}; expected one of {list(gain_names)}"
    parts = []
    if gain_names:
        parts.append(f"gains{' of ' + owner if owner else ''} are {sorted(gain_names)}")
    if arm_names:
        parts.append(f"arm parameters are {list(arm_names)}")
    if extra_names:
        parts.append(f"other names are {list(extra_names)}")
    if per_joint:
        parts.append("or NAME_i for joint i")
    return f"{label}: unknown name {name!r}; " + ", ".join(parts)
