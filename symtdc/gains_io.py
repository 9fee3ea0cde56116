"""Observer gains from presets, ``--set`` overrides and designed-gains JSON files."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from symtdc.controllers.observer import ObserverGains
from symtdc.errors import DimensionError, ParameterError, SymtdcInputError, UnknownNameError

PRESETS: tuple[str, ...] = ("default", "paper")


def preset_gains(name: str, n: int) -> ObserverGains:
    """``"paper"`` (section 5, n = 2 only) or ``"default"`` (the paper's for n = 2, else
    joint 1's values on every joint)."""
    if name not in PRESETS:
        raise UnknownNameError(f"preset: unknown {name!r}; expected one of {list(PRESETS)}")
    if name == "paper":
        if n != 2:
            raise DimensionError(f"preset 'paper' is for 2 joints, got links={n}")
        return ObserverGains.paper()
    return ObserverGains.default(n)


def gains_from_dict(d: Mapping[str, Any]) -> ObserverGains:
    """ObserverGains from ``ObserverGains.as_dict()`` (lists for the diagonals)."""
    names = [f for f in ObserverGains.__dataclass_fields__]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise UnknownNameError(f"gains: unknown observer gain(s) {unknown}; expected {names}")
    missing = [k for k in ("T", "L1", "L2", "chi") if k not in d]
    if missing:
        raise ParameterError(f"gains: missing {missing}")
    return ObserverGains(**{k: tuple(x) if isinstance(x, list) else x for k, x in d.items()})


def load_observer_gains(path: str | Path) -> ObserverGains:
    """Observer gains from a JSON file with a key ``"gains"`` (``symtdc lmi design --json``).

    Raises
    ------
    SymtdcInputError
        If the file cannot be read, is not JSON, or has no valid ``"gains"``.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as exc:
        raise SymtdcInputError(f"observer gains: cannot read {str(p)!r} ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise SymtdcInputError(f"observer gains: {str(p)!r} is not JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("gains"), dict):
        raise SymtdcInputError(
            f'observer gains: {str(p)!r} has no object "gains" (expected the JSON of '
            "'symtdc lmi design --json')"
        )
    return gains_from_dict(data["gains"])
