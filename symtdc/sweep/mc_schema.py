"""The JSON Schema of a Monte Carlo spec, checked before any draw or run.

A spec is an object with ``runs`` (an integer, 1 to :data:`MAX_RUNS`), ``seed`` (an
integer >= 0) and ``parameters``: names mapped to one distribution each, either
``{"dist": KIND, ...}`` (the value itself) or ``{"scale": KIND, ...}`` (a factor on the
nominal value), never both. ``uniform`` takes ``low`` and ``high``; ``normal`` takes
``std`` (>= 0) and an optional ``mean``. Nothing else is allowed: an unknown key is an
error, not ignored. JSON numbers must be finite and keys must not repeat
(:func:`load_spec_text`).
"""

from __future__ import annotations

import json
import math
from typing import Any

from symtdc.errors import ParameterError

#: the most runs one spec may ask for (each case is held in memory before the runs start)
MAX_RUNS = 1_000_000
MAX_SEED = 2**63 - 1

_NUMBER = {"type": "number"}
_KIND = {"enum": ["uniform", "normal"]}

SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "runs": {"type": "integer", "minimum": 1, "maximum": MAX_RUNS},
        "seed": {"type": "integer", "minimum": 0, "maximum": MAX_SEED},
        "parameters": {
            "type": "object",
            "minProperties": 1,
            "additionalProperties": {"$ref": "#/$defs/distribution"},
        },
    },
    "required": ["parameters"],
    "$defs": {
        "distribution": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "dist": _KIND,
                "scale": _KIND,
                "low": _NUMBER,
                "high": _NUMBER,
                "mean": _NUMBER,
                "std": {"type": "number", "minimum": 0},
            },
            "oneOf": [{"required": ["dist"]}, {"required": ["scale"]}],
            # each kind: the keys it needs, and the other kind's keys, which it refuses
            "allOf": [
                {
                    "if": {"anyOf": [{"properties": {k: {"const": kind}}, "required": [k]}
                                     for k in ("dist", "scale")]},
                    "then": {"required": needs,
                             "not": {"anyOf": [{"required": [k]} for k in refuses]}},
                }
                for kind, needs, refuses in (
                    ("uniform", ["low", "high"], ["mean", "std"]),
                    ("normal", ["std"], ["low", "high"]),
                )
            ],
        }
    },
}  # fmt: skip


_TYPES = {"integer": "an integer", "number": "a number", "object": "an object {...}"}


def _explain(error: Any) -> str:
    """A one-line reason for a schema error."""
    where = ".".join(str(p) for p in error.absolute_path) or "the spec"
    v = error.validator
    if v == "additionalProperties":
        return f"{where}: {error.message}"
    if v == "oneOf":
        return f'{where}: give exactly one of "dist" (the value) or "scale" (a factor)'
    if v == "not":
        kind = error.instance.get("dist", error.instance.get("scale"))
        allowed = "low and high" if kind == "uniform" else "std and mean"
        return f"{where}: a {kind!r} distribution takes {allowed} only"
    if v == "required" and not error.absolute_path:
        return 'the spec needs "parameters": a map of names to distributions'
    if v in ("minimum", "maximum"):
        op = ">=" if v == "minimum" else "<="
        return f"{where} must be {op} {error.validator_value}, got {error.instance!r}"
    if v == "type":
        want = _TYPES.get(error.validator_value, error.validator_value)
        return f"{where} must be {want}, got {json.dumps(error.instance)}"
    return f"{where}: {error.message}"


def validate_spec(spec: Any, label: str = "monte carlo") -> None:
    """Check ``spec`` against :data:`SCHEMA`.

    Raises
    ------
    ParameterError
        With the first problem found, where it is and why.
    """
    import jsonschema

    validator = jsonschema.Draft202012Validator(SCHEMA)
    errors = sorted(validator.iter_errors(spec), key=lambda e: (len(e.absolute_path), e.path))
    if errors:
        best = jsonschema.exceptions.best_match(errors)
        raise ParameterError(f"{label}: {_explain(best)}")


def check_override(key: str, value: Any, flag: str) -> None:
    """Check a command-line override (``--runs``, ``--mc-seed``) of the spec's ``key``."""
    import jsonschema

    try:
        jsonschema.validate(value, SCHEMA["properties"][key])
    except jsonschema.ValidationError as exc:
        raise ParameterError(f"{flag}: {exc.message}") from None


def load_spec_text(text: str, source: str) -> Any:
    """Parse JSON, refusing repeated keys and NaN or infinite numbers."""

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, val in items:
            if k in out:
                raise ParameterError(f"--monte-carlo: {source} repeats the key {k!r}")
            out[k] = val
        return out

    def constant(name: str) -> float:
        raise ParameterError(f"--monte-carlo: {source} holds {name}; numbers must be finite")

    def number(digits: str) -> float:  # JSON spells 1e400, a float holds it as infinity
        x = float(digits)
        return x if math.isfinite(x) else constant(str(x))

    try:
        return json.loads(
            text, object_pairs_hook=pairs, parse_constant=constant, parse_float=number
        )
    except json.JSONDecodeError as exc:
        raise ParameterError(f"--monte-carlo: {source} is not valid JSON ({exc})") from None
