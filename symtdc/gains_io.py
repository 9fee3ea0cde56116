"""Gains files (``"format": "symtdc-gains/2"``), presets and ``--set`` overrides.

One file carries a controller's gains from one command to the next, with the loop they
were designed, tuned or simulated on and the certificates they passed there: ``symtdc
lmi design --save-gains``, ``symtdc simulate --save-gains`` and ``symtdc tune`` write it;
``--gains`` of ``simulate``, ``sweep``, ``tune``, ``lmi check``, ``lmi design``, ``tde
check`` and ``codegen`` read it. The layout (docs/lmi.md, "The gains file")::

    {
      "format": "symtdc-gains/2",
      "controller": "velocity-free",
      "joints": 2,
      "gains": {"Mbar": {"value": [0.05, 0.04], "unit": "kg m^2"}, ...},
      "observer": {"T": {"value": [10.0, 10.0], "unit": "1/s"}, ...},
      "scenario": {"measurement": "difference", "h": 0.001, ...},
      "certificates": {"lemma1": {...}, "lemma2": {...}, "closed_loop": {...}},
      "provenance": {"written_by": "symtdc lmi design", ...}
    }

``gains`` holds the control law's gains, ``observer`` the observer's (only for a
controller that runs on the observer); every entry has its value (a number, or a list
of one per joint) and its unit, which must be the unit the gains class declares
(:meth:`symtdc.controllers.Gains.units`). ``scenario`` (the loop, by the names of
:class:`symtdc.experiment.Experiment`, :mod:`symtdc.scenario`), ``certificates`` and an
``infeasible`` note (a ``tune`` that found no feasible gains) are of format 2, which is
validated by a JSON schema (:mod:`symtdc.gains_schema`); a ``symtdc-gains/1`` file has
none of them and reads as before. ``provenance`` is free-form and not read. Every check
names the file and the key: format, duplicate keys, controller, joint count, unknown or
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

from symtdc._outputs import plain, write_atomic
from symtdc.controllers.observer import ObserverGains
from symtdc.errors import DimensionError, ParameterError, SymtdcInputError, UnknownNameError

#: the format every command writes
FORMAT = "symtdc-gains/2"
#: the first format: gains only, no scenario or certificates; still read
FORMAT_V1 = "symtdc-gains/1"
FORMATS: tuple[str, ...] = (FORMAT, FORMAT_V1)
PRESETS: tuple[str, ...] = ("default", "paper")
SECTIONS: tuple[str, ...] = ("gains", "observer")
#: keys of format 2 beyond those of format 1
V2_KEYS: frozenset[str] = frozenset({"scenario", "certificates", "infeasible"})
TOP_KEYS_V1: frozenset[str] = frozenset({"format", "controller", "joints", *SECTIONS, "provenance"})
TOP_KEYS: frozenset[str] = TOP_KEYS_V1 | V2_KEYS
#: the observer's gains, written under ``observer``
OBSERVER_NAMES: frozenset[str] = frozenset(ObserverGains.__dataclass_fields__)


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
    format
        ``"symtdc-gains/2"`` or ``"symtdc-gains/1"``.
    scenario
        The loop the gains were designed, tuned or simulated on, by the keywords of
        :class:`~symtdc.experiment.Experiment` (only those the producer knew); ``None``
        for a format-1 file.
    certificates
        What the gains passed on that loop (``lemma1``, ``lemma2``, ``closed_loop``).
    infeasible
        Why the gains are not certified (``tune`` found no feasible candidate), or
        ``None``; consumers refuse such a file unless ``--allow-uncertified``.
    written_by
        The producer, from the provenance (``"symtdc tune"``), or ``""``.
    """

    path: Path
    controller: str
    joints: int
    law: dict[str, Any]
    observer: dict[str, Any] | None
    units: dict[str, str] = field(default_factory=dict)
    sha256: str = ""
    format: str = FORMAT_V1
    scenario: dict[str, Any] | None = None
    certificates: dict[str, Any] = field(default_factory=dict)
    infeasible: str | None = None
    written_by: str = ""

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
            law_units = {k: u for k, u in declared.items() if k not in OBSERVER_NAMES}
            obs_units = {k: u for k, u in declared.items() if k in OBSERVER_NAMES}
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


def load_json(path: str | Path, what: str = "gains file") -> tuple[Any, bytes]:
    """The JSON of ``path`` and its bytes; any failure is one line naming the file.

    Refuses a file that cannot be read, is not UTF-8 text (a binary file), is not JSON,
    or names a key twice in one object (JSON would keep the last value silently).

    Raises
    ------
    GainsFileError
        With ``what`` and the file in the message.
    """
    p = Path(path)
    where = str(p)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise GainsFileError(f"{what}: cannot read {where!r} ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise GainsFileError(
            f"{what}: {where!r} is not a text file (byte {exc.start} is not UTF-8); "
            "expected the JSON of a gains file"
        ) from None

    def unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, x in pairs:
            if k in out:
                raise GainsFileError(
                    f"{where}: {k}: duplicate key (an object names it twice; which value "
                    "is meant is unknown)"
                )
            out[k] = x
        return out

    try:
        return json.loads(text, object_pairs_hook=unique), raw
    except json.JSONDecodeError as exc:
        raise GainsFileError(f"{what}: {where!r} is not JSON ({exc})") from None


def read_gains(path: str | Path) -> GainsFile:
    """Read and check a gains file (module docstring); see :meth:`GainsFile.apply`.

    Raises
    ------
    GainsFileError
        If the file cannot be read, is not UTF-8 JSON, names a key twice, is of neither
        format, has a malformed, non-finite or unit-less entry, or (format 2) breaks the
        schema of :mod:`symtdc.gains_schema`.
    """
    return _gains_file(Path(path), *load_json(path))


def _gains_file(p: Path, data: Any, raw: bytes) -> GainsFile:
    where = str(p)
    if not isinstance(data, dict):
        raise GainsFileError(f'{where}: expected a JSON object with "format": {FORMAT!r}')
    fmt = data.get("format")
    if fmt not in FORMATS:
        raise GainsFileError(
            f"{where}: format: expected one of {list(FORMATS)}, got {fmt!r} (write the "
            "file with --save-gains)"
        )
    keys = TOP_KEYS if fmt == FORMAT else TOP_KEYS_V1
    unknown = sorted(set(data) - keys)
    if unknown:
        raise GainsFileError(f"{where}: {unknown[0]}: unknown key; expected {sorted(keys)}")
    controller = data.get("controller")
    if not isinstance(controller, str):
        raise GainsFileError(f"{where}: controller: expected a controller name, got {controller!r}")
    joints = data.get("joints")
    if isinstance(joints, bool) or not isinstance(joints, int) or joints < 1:
        raise GainsFileError(f"{where}: joints: expected a positive integer, got {joints!r}")
    sections: dict[str, dict[str, Any] | None] = dict.fromkeys(SECTIONS)
    units: dict[str, str] = {}
    for section in SECTIONS:
        block = data.get(section)
        if block is None:
            continue
        if not isinstance(block, dict):
            raise GainsFileError(f"{where}: {section}: expected an object of entries")
        values: dict[str, Any] = {}
        for name, entry in block.items():
            key = f"{section}.{name}"
            values[name], units[key] = _entry(key, where, entry, joints)
        sections[section] = values
    law = sections["gains"]
    if law is None:
        raise GainsFileError(f"{where}: gains: missing (the control law's gains)")
    if fmt == FORMAT:
        from symtdc.gains_schema import validate

        validate(data, where)
    prov = data.get("provenance")
    written_by = prov.get("written_by", "") if isinstance(prov, dict) else ""
    return GainsFile(
        path=p,
        controller=controller,
        joints=joints,
        law=law,
        observer=sections["observer"],
        units=units,
        sha256=hashlib.sha256(raw).hexdigest(),
        format=str(fmt),
        scenario=data.get("scenario") if fmt == FORMAT else None,
        certificates=dict(data.get("certificates") or {}),
        infeasible=data.get("infeasible"),
        written_by=written_by if isinstance(written_by, str) else "",
    )


def gains_document(
    controller: str,
    gains: Any,
    provenance: Mapping[str, Any] | None = None,
    *,
    scenario: Mapping[str, Any] | None = None,
    certificates: Mapping[str, Any] | None = None,
    infeasible: str | None = None,
) -> dict[str, Any]:
    """The JSON document (format 2) of a gains file for ``controller`` with ``gains``.

    ``scenario`` is the loop (:func:`symtdc.scenario.scenario_of`), ``certificates`` what
    the gains passed on it (:mod:`symtdc.scenario`), ``infeasible`` why they are not
    certified; each is left out when not given.
    """
    values, units = plain(gains.values()), gains.units()

    def entries(names: Sequence[str]) -> dict[str, Any]:
        return {k: {"value": values[k], "unit": units[k]} for k in names}

    doc: dict[str, Any] = {
        "format": FORMAT,
        "controller": controller,
        "joints": gains.n,
        "gains": entries([k for k in values if k not in OBSERVER_NAMES]),
    }
    if any(k in OBSERVER_NAMES for k in values):
        doc["observer"] = entries([k for k in values if k in OBSERVER_NAMES])
    if scenario is not None:
        doc["scenario"] = dict(scenario)
    if certificates:
        doc["certificates"] = dict(certificates)
    if infeasible is not None:
        doc["infeasible"] = infeasible
    if provenance:
        doc["provenance"] = dict(provenance)
    return doc


def write_gains(
    path: str | Path,
    controller: str,
    gains: Any,
    provenance: Mapping[str, Any] | None = None,
    **v2: Any,
) -> Path:
    """Write a gains file atomically (folders created) and return its path; ``v2`` are
    the keywords ``scenario``, ``certificates``, ``infeasible`` of :func:`gains_document`.
    The document is validated against the schema before it is written."""
    from symtdc.gains_schema import validate

    p = Path(path)
    doc = gains_document(controller, gains, provenance, **v2)
    validate(doc, str(p))
    p.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(p, dump_gains(doc))


def dump_gains(doc: Mapping[str, Any]) -> str:
    """JSON text of a gains document, one entry per line."""
    lines = []
    for key, value in doc.items():
        if key in SECTIONS or (key == "scenario" and value):
            rows = [f"    {json.dumps(k)}: {json.dumps(e)}" for k, e in value.items()]
            lines.append(f"  {json.dumps(key)}: {{\n" + ",\n".join(rows) + "\n  }")
        elif key == "certificates":
            text = json.dumps(value, indent=2).replace("\n", "\n  ")
            lines.append(f"  {json.dumps(key)}: {text}")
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


def open_gains(path: str | Path, flag: str = "--gains") -> GainsFile | ObserverGains:
    """A gains file (:func:`read_gains`), or the observer gains of an older ``symtdc lmi
    design --json`` report (an object ``"gains"`` and no ``"format"``).

    Raises
    ------
    SymtdcInputError
        One line naming the file: unreadable, binary, not JSON, a duplicate key, or
        neither kind of file.
    """
    p = Path(path)
    data, raw = load_json(p, f"{flag}")
    if isinstance(data, dict) and "format" in data:
        return _gains_file(p, data, raw)
    if not isinstance(data, dict) or not isinstance(data.get("gains"), dict):
        raise SymtdcInputError(
            f'{flag}: {str(p)!r} is neither a gains file ("format": "{FORMAT}") nor '
            "the JSON of 'symtdc lmi design --json' (an object \"gains\")"
        )
    # the report's "gains" is ObserverGains.as_dict() (lists for the diagonals)
    d, names = data["gains"], list(ObserverGains.__dataclass_fields__)
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise UnknownNameError(f"gains: unknown observer gain(s) {unknown}; expected {names}")
    missing = [k for k in ("T", "L1", "L2", "chi") if k not in d]
    if missing:
        raise ParameterError(f"gains: missing {missing}")
    return ObserverGains(**{k: tuple(x) if isinstance(x, list) else x for k, x in d.items()})


def load_observer_gains(path: str | Path) -> ObserverGains:
    """Observer gains from a gains file's ``observer`` section, or from the ``"gains"``
    of a ``symtdc lmi design --json`` report (the older form).

    Raises
    ------
    SymtdcInputError
        If the file cannot be read, is not JSON, or has no valid observer gains.
    """
    got = open_gains(path, "observer gains")
    if isinstance(got, GainsFile):
        return got.apply(ObserverGains.default(got.joints), got.controller, observer_only=True)
    return got
