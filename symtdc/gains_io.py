"""Gains files (``"format": "symtdc-gains/1"``), presets and ``--set`` overrides.

One file carries a controller's gains from one command to the next: ``symtdc lmi
design --save-gains`` and ``symtdc simulate --save-gains`` write it; ``--gains`` of
``simulate``, ``sweep``, ``lmi check``, ``lmi design`` and ``codegen`` read it. The
layout (docs/lmi.md, "The gains file")::

    {
      "format": "symtdc-gains/1",
      "controller": "velocity-free",
      "joints": 2,
      "gains": {"Mbar": {"value": [0.05, 0.04], "unit": "kg m^2"}, ...},
      "observer": {"T": {"value": [10.0, 10.0], "unit": "1/s"}, ...},
      "provenance": {"written_by": "symtdc lmi design", ...}
    }

``gains`` holds the control law's gains, ``observer`` the observer's (only for a
controller that runs on the observer); every entry has its value (a number, or a list
of one per joint) and its unit, which must be the unit the gains class declares
(:meth:`symtdc.controllers.Gains.units`). ``provenance`` is free-form and not read.
Every check names the file and the key: format, controller, joint count, unknown or
missing entries, units, non-finite values.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from symtdc.controllers.observer import ObserverGains
from symtdc.errors import DimensionError, ParameterError, SymtdcInputError, UnknownNameError

FORMAT = "symtdc-gains/1"
PRESETS: tuple[str, ...] = ("default", "paper")
SECTIONS: tuple[str, ...] = ("gains", "observer")
TOP_KEYS: frozenset[str] = frozenset({"format", "controller", "joints", *SECTIONS, "provenance"})


class GainsFileError(SymtdcInputError):
    """A gains file that cannot be used (CLI exit code 2); the message names the key."""


@dataclass(frozen=True)
class GainsFile:
    """A validated gains file, not yet matched to a controller.

    Attributes
    ----------
    path
        Where it was read from.
    controller
        The controller it is for.
    joints
        Number of joints.
    law, observer
        Values by gain name (floats, or tuples of one per joint); ``observer`` is
        ``None`` when the file has no observer section.
    units
        Unit of each entry as written, by ``section.name``.
    sha256
        SHA-256 of the file's bytes (hex).
    """

    path: Path
    controller: str
    joints: int
    law: dict[str, Any]
    observer: dict[str, Any] | None
    units: dict[str, str] = field(default_factory=dict)
    sha256: str = ""

    def apply(self, gains: Any, controller: str, *, observer_only: bool = False) -> Any:
        """``gains`` (a :class:`~symtdc.controllers.Gains`) with this file's values.

        Parameters
        ----------
        gains
            The preset gains of ``controller`` with its velocity source; they fix which
            entries the file must hold and their units.
        controller
            The controller they are for (must be the file's).
        observer_only
            Take the observer section only (``lmi check``), for any controller.

        Raises
        ------
        GainsFileError
            For another controller or joint count, an unknown or a missing entry, or a
            unit other than the declared one.
        """
        where = str(self.path)
        if not observer_only and controller != self.controller:
            raise GainsFileError(
                f"{where}: controller: the file is for {self.controller!r}, not {controller!r}"
            )
        if self.joints != gains.n:
            raise GainsFileError(
                f"{where}: joints: the file has gains for {self.joints} joints, "
                f"the arm has {gains.n} (--links)"
            )
        declared = gains.units()
        if observer_only:
            wanted = {"observer": ObserverGains.default(gains.n).units()}
        else:
            law_units = {k: u for k, u in declared.items() if k not in _observer_names()}
            obs_units = {k: u for k, u in declared.items() if k in _observer_names()}
            wanted = {"gains": law_units}
            if obs_units:
                wanted["observer"] = obs_units
            elif self.observer is not None:
                raise GainsFileError(
                    f"{where}: observer: {controller!r} runs on measured velocity and has no "
                    "observer gains (add --velocity observer, or drop the section)"
                )
        changes: dict[str, Any] = {}
        for section, units in wanted.items():
            values = self.law if section == "gains" else self.observer
            if values is None:
                raise GainsFileError(
                    f"{where}: {section}: missing; {controller!r} needs {sorted(units)}"
                )
            unknown = sorted(set(values) - set(units))
            if unknown:
                raise GainsFileError(
                    f"{where}: {section}.{unknown[0]}: unknown gain; {section} of "
                    f"{controller!r} are {list(units)}"
                )
            for name, unit in units.items():
                key = f"{section}.{name}"
                if name not in values:
                    raise GainsFileError(f"{where}: {key}: missing (unit {unit})")
                if self.units[key] != unit:
                    raise GainsFileError(
                        f"{where}: {key}: unit {self.units[key]!r}, expected {unit!r}"
                    )
                changes[name] = values[name]
        if observer_only:
            return ObserverGains.default(gains.n).replace(**changes)
        try:
            return gains.replace(**changes)
        except (DimensionError, ParameterError) as exc:
            raise GainsFileError(f"{where}: {exc}") from None


def _observer_names() -> frozenset[str]:
    return frozenset(ObserverGains.__dataclass_fields__)


def _number(key: str, where: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise GainsFileError(f"{where}: {key}: expected a number, got {x!r}")
    if not math.isfinite(x):
        raise GainsFileError(f"{where}: {key}: non-finite value {x!r}")
    return float(x)


def _entry(key: str, where: str, entry: Any, joints: int) -> tuple[Any, str]:
    if not isinstance(entry, dict) or set(entry) != {"value", "unit"}:
        raise GainsFileError(
            f'{where}: {key}: expected {{"value": ..., "unit": "..."}}, got {entry!r}'
        )
    unit = entry["unit"]
    if not isinstance(unit, str) or not unit:
        raise GainsFileError(f"{where}: {key}: unit must be a non-empty string, got {unit!r}")
    value = entry["value"]
    if isinstance(value, list):
        if len(value) != joints:
            raise GainsFileError(
                f"{where}: {key}: {len(value)} values, the file says joints = {joints}"
            )
        return tuple(_number(key, where, x) for x in value), unit
    return _number(key, where, value), unit


def read_gains(path: str | Path) -> GainsFile:
    """Read and check a gains file (module docstring); see :meth:`GainsFile.apply`.

    Raises
    ------
    GainsFileError
        If the file cannot be read, is not JSON, is not ``symtdc-gains/1``, or has a
        malformed, non-finite or unit-less entry.
    """
    p = Path(path)
    where = str(p)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise GainsFileError(f"gains file: cannot read {where!r} ({exc.strerror})") from None
    try:
        data = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GainsFileError(f"gains file: {where!r} is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise GainsFileError(f'{where}: expected a JSON object with "format": {FORMAT!r}')
    if data.get("format") != FORMAT:
        raise GainsFileError(
            f"{where}: format: expected {FORMAT!r}, got {data.get('format')!r} (write the "
            "file with --save-gains)"
        )
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise GainsFileError(f"{where}: {unknown[0]}: unknown key; expected {sorted(TOP_KEYS)}")
    controller = data.get("controller")
    if not isinstance(controller, str):
        raise GainsFileError(f"{where}: controller: expected a controller name, got {controller!r}")
    joints = data.get("joints")
    if isinstance(joints, bool) or not isinstance(joints, int) or joints < 1:
        raise GainsFileError(f"{where}: joints: expected a positive integer, got {joints!r}")
    sections: dict[str, dict[str, Any] | None] = {}
    units: dict[str, str] = {}
    for section in SECTIONS:
        block = data.get(section)
        if block is None:
            sections[section] = None
            continue
        if not isinstance(block, dict):
            raise GainsFileError(f"{where}: {section}: expected an object of entries")
        values = {}
        for name, entry in block.items():
            values[name], units[f"{section}.{name}"] = _entry(
                f"{section}.{name}", where, entry, joints
            )
        sections[section] = values
    if sections["gains"] is None:
        raise GainsFileError(f"{where}: gains: missing (the control law's gains)")
    return GainsFile(
        p,
        controller,
        joints,
        sections["gains"],  # type: ignore[arg-type]
        sections["observer"],
        units,
        hashlib.sha256(raw).hexdigest(),
    )


def gains_document(
    controller: str, gains: Any, provenance: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The JSON document of a gains file for ``controller`` with ``gains``."""
    values, units = gains.values(), gains.units()
    obs = _observer_names()

    def entries(names: Sequence[str]) -> dict[str, Any]:
        out = {}
        for k in names:
            v = values[k]
            out[k] = {"value": list(v) if isinstance(v, tuple) else v, "unit": units[k]}
        return out

    doc: dict[str, Any] = {
        "format": FORMAT,
        "controller": controller,
        "joints": gains.n,
        "gains": entries([k for k in values if k not in obs]),
    }
    if any(k in obs for k in values):
        doc["observer"] = entries([k for k in values if k in obs])
    if provenance:
        doc["provenance"] = dict(provenance)
    return doc


def write_gains(
    path: str | Path, controller: str, gains: Any, provenance: Mapping[str, Any] | None = None
) -> Path:
    """Write a gains file atomically (folders created) and return its path."""
    from symtdc._atomic import write_atomic

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(p, dump_gains(gains_document(controller, gains, provenance)))


def dump_gains(doc: Mapping[str, Any]) -> str:
    """JSON text of a gains document, one entry per line."""
    lines = []
    for key, value in doc.items():
        if key in SECTIONS:
            rows = [f"    {json.dumps(k)}: {json.dumps(e)}" for k, e in value.items()]
            lines.append(f"  {json.dumps(key)}: {{\n" + ",\n".join(rows) + "\n  }")
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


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


def is_gains_file(path: str | Path) -> bool:
    """True if ``path`` reads as JSON with ``"format": "symtdc-gains/1"``."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == FORMAT


def load_observer_gains(path: str | Path) -> ObserverGains:
    """Observer gains from a gains file's ``observer`` section, or from the ``"gains"``
    of a ``symtdc lmi design --json`` report (the older form).

    Raises
    ------
    SymtdcInputError
        If the file cannot be read, is not JSON, or has no valid observer gains.
    """
    p = Path(path)
    if is_gains_file(p):
        gf = read_gains(p)
        return gf.apply(ObserverGains.default(gf.joints), gf.controller, observer_only=True)
    try:
        data = json.loads(p.read_text())
    except OSError as exc:
        raise SymtdcInputError(f"observer gains: cannot read {str(p)!r} ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise SymtdcInputError(f"observer gains: {str(p)!r} is not JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("gains"), dict):
        raise SymtdcInputError(
            f'observer gains: {str(p)!r} is neither a gains file ("format": "{FORMAT}") nor '
            "the JSON of 'symtdc lmi design --json' (an object \"gains\")"
        )
    return gains_from_dict(data["gains"])
