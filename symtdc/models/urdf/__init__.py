"""URDF models: Pinocchio parses the file, our recursive algorithms (RNEA, CRBA, ABA in
CasADi SX) give the symbolic dynamics (docs/robots.md).

The names below are loaded on first use (PEP 562), so that importing the robot table
(:mod:`symtdc.models.urdf.robots`) does not import the algorithms.
"""

from __future__ import annotations

import importlib
from typing import Any

#: exported name -> the module of this package that defines it
_EXPORTS = {
    name: module
    for module, names in (
        ("load", "INSTALL_HINT MissingExtraError import_pinocchio load_pinocchio"),
        ("load", "build_tree_model load_urdf"),
        ("params", "URDF_THETA_FIELDS UrdfParams urdf_layout"),
    )
    for name in names.split()
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def __dir__() -> list[str]:
    return __all__
