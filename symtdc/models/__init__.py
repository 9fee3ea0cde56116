"""Symbolic robot models: the Euler–Lagrange planar arm and the paper's printed eq. (48)."""

from __future__ import annotations

from typing import Literal, get_args

from symtdc.errors import DimensionError, UnknownNameError
from symtdc.models.base import Friction, RobotModel, ldl_solve
from symtdc.models.lagrange import build_lagrange
from symtdc.models.printed import build_printed

ModelName = Literal["printed", "lagrange"]
MODEL_NAMES: tuple[str, ...] = get_args(ModelName)


def build_model(
    name: str,
    n: int = 2,
    *,
    friction: Friction = "sign",
    friction_velocity: float = 1e-3,
) -> RobotModel:
    """Build a model by name.

    Parameters
    ----------
    name
        ``"printed"`` (eq. (48) as printed, n = 2 only) or ``"lagrange"`` (n links).
    n
        Number of links.
    friction, friction_velocity
        Friction law, see :func:`symtdc.models.base.friction_expr`.
    """
    if name not in MODEL_NAMES:
        raise UnknownNameError(f"model: unknown name {name!r}; expected one of {list(MODEL_NAMES)}")
    if name == "printed":
        if n != 2:
            raise DimensionError(f"model 'printed' is eq. (48), a 2-link arm; got links={n}")
        return build_printed(friction, friction_velocity)
    return build_lagrange(n, friction, friction_velocity)


def __getattr__(name: str) -> object:
    """``load_urdf`` on first use (PEP 562): the URDF loader needs the ``robots`` extra."""
    if name == "load_urdf":
        from symtdc.models.urdf import load_urdf

        return load_urdf
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["MODEL_NAMES", "ModelName", "RobotModel", "build_model", "ldl_solve", "load_urdf"]
