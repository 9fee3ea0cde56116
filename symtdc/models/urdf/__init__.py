"""URDF models: Pinocchio parses the file, our recursive algorithms (RNEA, CRBA, ABA in
CasADi SX) give the symbolic dynamics (docs/robots.md)."""

from __future__ import annotations

from symtdc.models.urdf.load import (
    INSTALL_HINT,
    MissingExtraError,
    import_pinocchio,
    load_pinocchio,
    load_urdf,
)
from symtdc.models.urdf.model import build_tree_model
from symtdc.models.urdf.params import URDF_THETA_FIELDS, UrdfParams, urdf_layout

__all__ = [
    "INSTALL_HINT",
    "URDF_THETA_FIELDS",
    "MissingExtraError",
    "UrdfParams",
    "build_tree_model",
    "import_pinocchio",
    "load_pinocchio",
    "load_urdf",
    "urdf_layout",
]
