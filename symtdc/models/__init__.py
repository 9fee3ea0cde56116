"""Symbolic robot models, and model sources by name.

A model is named by one string everywhere (``--model``, the observer's model inside F,
reports): ``printed``, ``lagrange``, ``urdf:PATH`` or ``robot:NAME``. The planar arms are
the Euler–Lagrange n-link arm (:mod:`symtdc.models.lagrange`) and the paper's eq. (48)
exactly as printed (:func:`build_printed`). URDF models need the ``robots`` extra
(Pinocchio); without it their names fail with a one-line message saying what to install.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Literal, get_args

import casadi as ca

from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.models.base import Friction, RobotModel, assemble, friction_expr, ldl_solve, symbols
from symtdc.models.lagrange import build_lagrange

ModelName = Literal["printed", "lagrange"]
#: the planar arms' names
MODEL_NAMES: tuple[str, ...] = get_args(ModelName)
URDF_PREFIX = "urdf:"
ROBOT_PREFIX = "robot:"


def build_printed(friction: Friction = "sign", friction_velocity: float = 1e-3) -> RobotModel:
    """Build eq. (48) of the paper exactly as printed (model name ``"printed"``, n = 2).

    Kept on purpose (docs/models.md): the paper's figures were most likely made with it,
    and the model check must find its misprints (M12 = M21, C12, G1) on its own. Only m,
    l, g, Fc and Fv are used; lc and I have no place in eq. (48).
    """
    q, dq, theta, p = symbols(2)
    m1, m2 = p["m"][0], p["m"][1]
    l1, l2 = p["l"][0], p["l"][1]
    g = p["g"]
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    c12 = ca.cos(q[0] + q[1])
    M = ca.SX.zeros(2, 2)
    M[0, 0] = (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2
    M[0, 1] = m2 * l2**2 * c2  # as printed
    M[1, 0] = m2 * l2**2 * c2  # as printed
    M[1, 1] = m2 * l2**2
    C = ca.SX.zeros(2, 2)
    C[0, 0] = -m2 * l1 * l2 * dq[1] * s2
    C[0, 1] = -m2 * l1 * l2 * dq[0] * dq[1] * s2  # as printed
    C[1, 0] = m2 * l1 * l2 * dq[0] * s2
    G = ca.vertcat(
        ((m1 + m2) * l1 * ca.cos(q[1]) + m2 * l2 * c12) * g,  # cos q2 as printed
        m2 * l2 * c12 * g,
    )
    f = friction_expr(dq, p["Fc"], p["Fv"], friction, friction_velocity)
    return assemble("printed", q, dq, theta, M, C, G, f, friction, friction_velocity)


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


def check_spec(spec: str) -> str:
    """Validate a model name without loading anything; returns it unchanged."""
    if spec in MODEL_NAMES:
        return spec
    if spec.startswith(URDF_PREFIX):
        path = spec[len(URDF_PREFIX) :]
        if not path:
            raise ParameterError("model: 'urdf:' needs a path, e.g. urdf:arm.urdf")
        if Path(path).is_dir():
            raise ParameterError(f"model {spec!r}: {path!r} is a directory, not a URDF file")
        if not Path(path).is_file():
            raise ParameterError(f"model {spec!r}: no such file {path!r}")
        return spec
    if spec.startswith(ROBOT_PREFIX):
        from symtdc.models.urdf.robots import robot

        robot(spec[len(ROBOT_PREFIX) :])
        return spec
    raise UnknownNameError(
        f"model: unknown name {spec!r}; expected one of {list(MODEL_NAMES)}, urdf:PATH "
        "or a robot (--robot NAME)"
    )


def load_model(
    spec: str, n: int | None = None, friction: Friction = "sign", friction_velocity: float = 1e-3
) -> RobotModel:
    """The model named ``spec`` (URDF models cached per process: loading costs ~0.2 s)."""
    check_spec(spec)
    if spec in MODEL_NAMES:
        return build_model(
            spec, 2 if n is None else n, friction=friction, friction_velocity=friction_velocity
        )
    path = spec[len(URDF_PREFIX) :]
    key = str(Path(path).resolve()) if spec.startswith(URDF_PREFIX) else spec
    model = _load_file_model(spec.split(":", 1)[0], key, friction, float(friction_velocity))
    if n is not None and n != model.n:
        raise DimensionError(f"model {spec!r} has {model.n} joints, {n} were asked for")
    return model


@functools.lru_cache(maxsize=16)
def _load_file_model(
    kind: str, key: str, friction: Friction, friction_velocity: float
) -> RobotModel:
    if kind == "robot":
        from symtdc.models.urdf.robots import load_robot

        return load_robot(
            key[len(ROBOT_PREFIX) :], friction=friction, friction_velocity=friction_velocity
        )
    from symtdc.models.urdf import load_urdf

    return load_urdf(key, friction=friction, friction_velocity=friction_velocity)


def default_params(model: RobotModel) -> Any:
    """The model's default parameter object: ArmParams for planar models (the paper's arm
    for ``printed``), :class:`~symtdc.models.urdf.params.UrdfParams` from a file's theta."""
    if model.layout is None:
        from symtdc.params import ArmParams

        return ArmParams.paper() if model.name == "printed" else ArmParams.default(model.n)
    from symtdc.models.urdf.params import UrdfParams

    return UrdfParams.from_theta(model.n, model.theta_default)


def model_scenario(spec: str, model: RobotModel) -> Any:
    """The default scenario of a URDF model (:mod:`symtdc.models.urdf.scenario`), None for
    the planar arms. Robots take M̄ from their table, other files by the rule (cvxpy)."""
    if spec in MODEL_NAMES:
        return None
    from symtdc.models.urdf.scenario import scenario

    if spec.startswith(ROBOT_PREFIX):
        from symtdc.models.urdf.robots import robot

        r = robot(spec[len(ROBOT_PREFIX) :])
        return scenario(model, r.Mbar, r.observer, r.KS)
    Mbar, observer, KS = _file_gains(spec)
    return scenario(model, Mbar, observer, KS)


@functools.lru_cache(maxsize=16)
def _file_gains(spec: str) -> tuple[tuple[float, ...], dict[str, Any], float]:
    """M̄, observer gains and K_S of the scenario rule for a URDF file (they depend on M
    and n only, not on friction)."""
    from symtdc.models.urdf.scenario import design_scenario_gains

    return design_scenario_gains(load_model(spec))


def __getattr__(name: str) -> object:
    """``load_urdf`` on first use (PEP 562): the URDF loader needs the ``robots`` extra."""
    if name == "load_urdf":
        from symtdc.models.urdf import load_urdf

        return load_urdf
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "MODEL_NAMES",
    "ROBOT_PREFIX",
    "URDF_PREFIX",
    "ModelName",
    "RobotModel",
    "build_model",
    "build_printed",
    "check_spec",
    "default_params",
    "ldl_solve",
    "load_model",
    "load_urdf",
    "model_scenario",
]
