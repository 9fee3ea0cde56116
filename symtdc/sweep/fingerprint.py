"""What a sweep's rows depend on, stored beside its table so ``--resume`` can check it.

The fingerprint holds everything that defines a case's result apart from the case's own
changes: the base experiment's fields (with the names resolved: velocity source,
adaptive law, friction law), the resolved gains and arm parameters (so a gains file or
``--set`` is captured by value, not by path), the symtdc and CasADi versions, and a hash
of the closed-loop step Function (the model and controller as built). Options that only
change where or how fast batches run (backend, workers, batch size, cache) are left out:
a case gives the same row on every backend.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import casadi as ca

from symtdc import __version__
from symtdc._outputs import plain
from symtdc.experiment import Experiment, Resolved

#: Experiment fields left out: captured by value in ``gains`` and ``params`` instead
_BY_VALUE = ("sets", "observer_gains")


def fingerprint(base: Experiment, resolved: Resolved) -> dict[str, Any]:
    """The fingerprint of ``base`` without the step hash (module docstring)."""
    exp = {k: plain(v) for k, v in base.as_dict().items() if k not in _BY_VALUE}
    exp.update(velocity=resolved.velocity, adaptive=resolved.adaptive, friction=resolved.friction)
    params = {f.name: plain(getattr(resolved.params, f.name)) for f in fields(resolved.params)}
    return {
        "symtdc": __version__,
        "casadi": ca.__version__,
        "experiment": exp,
        "gains": plain(resolved.gains.values()),
        "params": params,
    }


def step_hash(step: ca.Function) -> str:
    """SHA-256 (first 16 hex digits) of the serialized closed-loop step."""
    return hashlib.sha256(step.serialize().encode()).hexdigest()[:16]


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, Mapping):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): d}


def differences(here: Mapping[str, Any], there: Mapping[str, Any]) -> list[str]:
    """What differs between two fingerprints, one phrase per entry (``here`` first)."""
    a, b = _flatten(here), _flatten(there)
    out = []
    for key in sorted(set(a) | set(b)):
        mine, theirs = a.get(key, "(absent)"), b.get(key, "(absent)")
        if mine != theirs:
            out.append(f"{key} is {mine!r} here, {theirs!r} there")
    return out
