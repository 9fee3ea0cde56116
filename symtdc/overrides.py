"""Overrides by name: ``KP=100,100`` on the command line, ``KP_2`` in a sweep.

One applier serves ``symtdc simulate`` and ``sweep`` (gains and arm parameters) and
``symtdc lmi`` (observer gains alone): :func:`apply_overrides`. Names are the paper's
symbols (docs/conventions.md): a gain of the controller, an arm parameter of
:class:`symtdc.params.ArmParams`, or, where the caller allows it, a per-joint entry
``NAME_i`` (1-based) and extra names the caller handles itself (``q0``, ``payload`` ...).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from symtdc.controllers.base import Gains
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.params import ArmParams

#: the arm parameters by name, from the dataclass (``m, l, lc, I, g, Fc, Fv``)
ARM_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ArmParams))
#: arm parameters with one value for the whole arm
ARM_SCALARS: frozenset[str] = frozenset({"g"})


def parse_set(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse one ``NAME=V1,V2,...`` override.

    Raises
    ------
    ParameterError
        If the text has no ``=``, an empty name, or a value that is not a number.
    """
    if "=" not in text:
        raise ParameterError(f"--set: expected NAME=VALUES such as KP=100,100, got {text!r}")
    name, _, rhs = text.partition("=")
    name = name.strip()
    if not name or not rhs.strip():
        raise ParameterError(f"--set: expected NAME=VALUES such as KP=100,100, got {text!r}")
    try:
        values = tuple(float(x) for x in rhs.split(","))
    except ValueError:
        raise ParameterError(
            f"--set {name}: values must be comma-separated numbers, got {rhs!r}"
        ) from None
    return name, values


def parse_sets(texts: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """Parse repeated ``--set`` arguments; a name given twice is an error."""
    out: dict[str, tuple[float, ...]] = {}
    for text in texts:
        name, values = parse_set(text)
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
    n: int | None = None,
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
    n
        Number of joints (default: from ``params`` or ``gains``).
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
    if n is None:
        n = params.n if params is not None else gains.n if gains is not None else 0
    gain_sizes = {f.name: f.size for f in gains.layout().fields} if gains is not None else {}
    gain_names = tuple(gain_sizes)
    sizes: dict[str, int | None] = params.sizes() if params is not None else {}
    arm_names = tuple(sizes)
    g_now = gains.values() if gains is not None else {}
    g_new: dict[str, Any] = {}
    a_new: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    for name, value in changes.items():
        base, index = split_joint(name) if per_joint else (name, None)
        known = base in gain_names or base in arm_names or base in extra_names
        if not known and index is not None:  # e.g. a gain whose symbol ends in _digit
            base, index = name, None
            known = base in gain_names or base in arm_names or base in extra_names
        if not known:
            raise UnknownNameError(
                _unknown(label, name, gain_names, arm_names, extra_names, owner, per_joint)
            )
        if base in extra_names:
            extra[name] = value
            continue
        if base in gain_names:
            size = gain_sizes[base]
            scalar = not isinstance(g_now[base], tuple)
            current = g_new.get(base, g_now[base])
            g_new[base] = _values(label, name, value, current, index, size, scalar, broadcast)
        else:
            scalar = sizes[base] is None
            current = a_new.get(base, getattr(params, base))
            a_new[base] = _values(
                label, name, value, current, index, sizes[base] or 1, scalar, broadcast
            )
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
    if isinstance(value, (tuple, list, np.ndarray)):
        vals = tuple(float(x) for x in value)
    else:
        vals = (float(value),)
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
        parts.append(
            f"gains of {owner} are {sorted(gain_names)}"
            if owner
            else f"gains are {sorted(gain_names)}"
        )
    if arm_names:
        parts.append(f"arm parameters are {list(arm_names)}")
    if extra_names:
        parts.append(f"other names are {list(extra_names)}")
    if per_joint:
        parts.append("or NAME_i for joint i")
    return f"{label}: unknown name {name!r}; " + ", ".join(parts)
