"""Robots that ship with the ``example-robot-data`` wheel (the ``robots`` extra).

One table, :data:`ROBOTS`: where each robot's URDF lies inside the wheel, which joints
are locked and where its payload sits. The wheel holds the files themselves, so nothing
is downloaded at run time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from symtdc.errors import UnknownNameError
from symtdc.models.base import Friction, RobotModel

if TYPE_CHECKING:
    from symtdc.models.urdf.scenario import Scenario


@dataclass(frozen=True)
class Robot:
    """One robot of example-robot-data.

    Attributes
    ----------
    name
        The ``--robot`` name.
    urdf
        Path of its URDF below the wheel's ``robots`` folder.
    locked
        Joints frozen at ``q_locked`` (fingers, grippers).
    q_locked
        Their positions.
    payload_frame
        Frame that carries the payload of theta.
    Mbar
        Diagonal M̄ of the default scenario, by the rule of
        :mod:`symtdc.models.urdf.scenario` (a test recomputes it).
    description
        One line for ``--help`` and docs/robots.md.
    """

    name: str
    urdf: str
    locked: tuple[str, ...]
    q_locked: tuple[float, ...]
    payload_frame: str | None
    Mbar: tuple[float, ...]
    description: str


ROBOTS: dict[str, Robot] = {
    r.name: r
    for r in (
        Robot(
            "panda",
            "panda_description/urdf/panda.urdf",
            ("panda_finger_joint1", "panda_finger_joint2"),
            (0.02, 0.02),
            "panda_hand_tcp",
            (0.0176, 0.0229, 0.0177, 0.0216, 0.00922, 0.0145, 0.00223),
            "Franka Emika Panda, 7 joints, fingers locked half open",
        ),
        Robot(
            "ur5",
            "ur_description/urdf/ur5_robot.urdf",
            (),
            (),
            "tool0",
            (0.283, 0.116, 0.0975, 0.0463, 0.132, 0.00903),
            "Universal Robots UR5, 6 joints",
        ),
        Robot(
            "ur10",
            "ur_description/urdf/ur10_robot.urdf",
            (),
            (),
            "tool0",
            (0.978, 0.241, 0.208, 0.00512, 0.00301, 0.000247),
            "Universal Robots UR10, 6 joints",
        ),
        Robot(
            "z1",
            "z1_description/urdf/z1.urdf",
            ("jointGripper",),
            (0.0,),
            "gripperMover",
            (0.00344, 0.00853, 0.00617, 0.00568, 0.00311, 0.000352),
            "Unitree Z1, 6 joints, gripper locked closed",
        ),
        Robot(
            "double_pendulum",
            "double_pendulum_description/urdf/double_pendulum.urdf",
            (),
            (),
            None,
            (0.000369, 0.000369),
            "double pendulum, 2 revolute joints about x",
        ),
    )
}
ROBOT_NAMES: tuple[str, ...] = tuple(ROBOTS)


def robot_data_dir() -> Path:
    """The ``robots`` folder of the installed example-robot-data wheel."""
    from importlib import metadata

    from symtdc.models.urdf.load import INSTALL_HINT, MissingExtraError

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise MissingExtraError(
            f"--robot needs example-robot-data, which is not installed: {INSTALL_HINT}"
        ) from None
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def robot(name: str) -> Robot:
    """The table entry of robot ``name``."""
    if name not in ROBOTS:
        raise UnknownNameError(f"robot: unknown name {name!r}; expected one of {list(ROBOTS)}")
    return ROBOTS[name]


def robot_urdf(name: str) -> Path:
    """Path of robot ``name``'s URDF in the installed wheel."""
    from symtdc.models.urdf.load import INSTALL_HINT, MissingExtraError

    path = robot_data_dir() / robot(name).urdf
    if not path.is_file():
        raise MissingExtraError(
            f"robot {name!r}: {path} is missing from example-robot-data; {INSTALL_HINT}"
        )
    return path


def load_robot(
    name: str, *, friction: Friction = "sign", friction_velocity: float = 1e-3
) -> RobotModel:
    """The symbolic model of robot ``name`` (its locked joints frozen, payload frame set)."""
    from symtdc.models.urdf.load import load_urdf

    r = robot(name)
    return load_urdf(
        robot_urdf(name),
        r.locked,
        r.q_locked or None,
        payload_frame=r.payload_frame,
        friction=friction,
        friction_velocity=friction_velocity,
        name=name,
    )


def robot_scenario(name: str, model: RobotModel | None = None) -> Scenario:
    """The default scenario of robot ``name`` (reference, q0, gains, Lemma 2 check)."""
    from symtdc.models.urdf.scenario import scenario

    return scenario(model if model is not None else load_robot(name), robot(name).Mbar)
