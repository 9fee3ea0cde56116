"""Model sources by name: the planar arms, a URDF file, a robot of example-robot-data.

A model is named by one string everywhere (``--model``, the observer's model inside F,
reports): ``printed``, ``lagrange``, ``urdf:PATH`` or ``robot:NAME``. URDF models need
the ``robots`` extra (Pinocchio); without it their names fail with a one-line message
saying what to install.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.models.base import Friction, RobotModel

PLANAR_NAMES: tuple[str, ...] = ("printed", "lagrange")
URDF_PREFIX = "urdf:"
ROBOT_PREFIX = "robot:"


def check_spec(spec: str) -> str:
    """Validate a model name without loading anything; returns it unchanged."""
    if spec in PLANAR_NAMES:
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
        f"model: unknown name {spec!r}; expected one of {list(PLANAR_NAMES)}, urdf:PATH "
        "or a robot (--robot NAME)"
    )


def load_model(
    spec: str, n: int | None = None, friction: Friction = "sign", friction_velocity: float = 1e-3
) -> RobotModel:
    """The model named ``spec`` (URDF models cached per process: loading costs ~0.2 s)."""
    check_spec(spec)
    if spec in PLANAR_NAMES:
        from symtdc.models import build_model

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
    if spec in PLANAR_NAMES:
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
