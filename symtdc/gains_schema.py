"""The JSON schema of a gains file of format 2 (``symtdc-gains/2``), and its check.

The ``scenario`` part is derived from the option fields the scenario is made of
(:func:`symtdc.scenario.scenario_options`): a field's kind, type, choices and default
give its JSON type, so an option added to the experiment is in the schema with no
second table. :mod:`symtdc.gains_io` checks the entries (units, joint counts, finite
values) itself, with messages that name the key; the schema adds the structure of the
whole file, the scenario and the certificates.
"""

from __future__ import annotations

import functools
from typing import Any

from symtdc.gains_io import FORMAT, GainsFileError

_NUMBER = {"type": "number"}
_NUMBERS = {"type": "array", "items": _NUMBER, "minItems": 1}
_MAYBE_NUMBER = {"type": ["number", "null"]}
_ENTRY = {
    "type": "object",
    "properties": {
        "value": {"oneOf": [_NUMBER, _NUMBERS]},
        "unit": {"type": "string", "minLength": 1},
    },
    "required": ["value", "unit"],
    "additionalProperties": False,
}


def _record(properties: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": False,
    }


_CERTIFICATES = _record(
    {
        "lemma1": _record(
            {
                "holds": {"type": "boolean"},
                "lipschitz": {"type": "number", "minimum": 0},
                "sampling": {
                    "oneOf": [
                        {"type": "null"},
                        _record(
                            {
                                "h": {"type": "number", "exclusiveMinimum": 0},
                                "substeps": {"type": "integer", "minimum": 1},
                            },
                            ["h", "substeps"],
                        ),
                    ]
                },
                "conditions": {
                    "type": "object",
                    "propertyNames": {"enum": ["1", "2", "3", "4", "5"]},
                    "additionalProperties": _record(
                        {"holds": {"type": "boolean"}, "margin": _MAYBE_NUMBER},
                        ["holds", "margin"],
                    ),
                    "minProperties": 4,
                },
                "summary": {"type": "string"},
            },
            ["holds", "conditions"],
        ),
        "lemma2": _record(
            {
                "holds": {"type": "boolean"},
                "worst_norm": {"type": "number", "minimum": 0},
                "margin": _NUMBER,
                "summary": {"type": "string"},
            },
            ["holds", "worst_norm", "margin"],
        ),
        "closed_loop": _record(
            {
                "time": {"type": "number", "exclusiveMinimum": 0},
                "stable": {"type": "boolean"},
                "stable_for": {"type": "number", "minimum": 0},
                "diverged_at": _MAYBE_NUMBER,
                "e_abs_max": {"type": "array", "items": _MAYBE_NUMBER},
                "e_max": _MAYBE_NUMBER,
                "settle": {"type": "number", "minimum": 0},
                "runs": {"type": "integer", "minimum": 1},
            },
            ["time", "stable"],
        ),
    },
    [],
)


def _field_schema(field: Any, opt: Any) -> dict[str, Any]:
    """The JSON type of one option field."""
    from symtdc.options import default_of

    if opt.kind in ("switch", "inverse"):
        return {"type": "boolean"}
    if opt.kind == "sets":
        return {"type": "object", "additionalProperties": _NUMBERS}
    nullable = default_of(field) is None
    if opt.kind == "floats":
        return {"oneOf": [_NUMBERS, {"type": "null"}]} if nullable else _NUMBERS
    kind = {int: "integer", float: "number"}.get(opt.type, "string")
    schema: dict[str, Any] = {"type": [kind, "null"] if nullable else kind}
    choices = opt.choice_list()
    if choices is not None:
        schema["enum"] = [*choices, None] if nullable else list(choices)
    return schema


@functools.cache
def schema() -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of a ``symtdc-gains/2`` file."""
    from symtdc.scenario import scenario_options

    scenario = {
        "type": "object",
        "properties": {k: _field_schema(f, o) for k, (_, f, o) in scenario_options().items()},
        "additionalProperties": False,
    }
    section = {"type": "object", "additionalProperties": _ENTRY}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "symtdc gains file, format 2",
        "type": "object",
        "properties": {
            "format": {"const": FORMAT},
            "controller": {"type": "string"},
            "joints": {"type": "integer", "minimum": 1},
            "gains": section,
            "observer": section,
            "scenario": scenario,
            "certificates": _CERTIFICATES,
            "infeasible": {"type": "string", "minLength": 1},
            "provenance": {"type": "object"},
        },
        "required": ["format", "controller", "joints", "gains"],
        "additionalProperties": False,
    }


def validate(doc: Any, where: str) -> None:
    """Check ``doc`` against :func:`schema`.

    Raises
    ------
    GainsFileError
        One line naming the file, the key path and what is wrong.
    """
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema())
    error = jsonschema.exceptions.best_match(validator.iter_errors(doc))
    if error is None:
        return
    key = ".".join(str(p) for p in error.absolute_path) or "(file)"
    text = " ".join(error.message.split())
    if len(text) > 200:
        text = text[:197] + "..."
    raise GainsFileError(f"{where}: {key}: {text}")
