"""The JSON schema of a gains file of format 2 (``symtdc-gains/2``), and its check.

The schema is the file ``symtdc/gains_schema.json`` (package data), less two parts
filled here: the format's ``const`` (:data:`symtdc.gains_io.FORMAT`) and the
``scenario``'s properties, derived from the option fields the scenario is made of
(:func:`symtdc.scenario.scenario_options`): a field's kind, type, choices and default
give its JSON type, so an option added to the experiment is in the schema with no
second table. :mod:`symtdc.gains_io` checks the entries (units, joint counts, finite
values) itself, with messages that name the key; the schema adds the structure of the
whole file, the scenario and the certificates.
"""

from __future__ import annotations

import functools
import json
from importlib.resources import files
from typing import Any

from symtdc.gains_io import FORMAT, GainsFileError
from symtdc.options import default_of

_NUMBERS = {"$ref": "#/$defs/numbers"}


def _field_schema(field: Any, opt: Any) -> dict[str, Any]:
    """The JSON type of one option field."""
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

    doc = json.loads(files("symtdc").joinpath("gains_schema.json").read_text("utf-8"))
    props = doc["properties"]
    props["format"] = {"const": FORMAT}
    props["scenario"]["properties"] = {
        k: _field_schema(f, o) for k, (_, f, o) in scenario_options().items()
    }
    return doc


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
