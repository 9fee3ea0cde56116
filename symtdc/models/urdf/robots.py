"""Robots that ship with the ``example-robot-data`` wheel (the ``robots`` extra).

One table, :data:`ROBOTS`: where each robot's URDF lies inside the wheel, which joints
are locked and where its payload sits. The wheel holds the files themselves, so nothing
is downloaded at run time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from symtdc.errors import UnknownNameError
from symtdc.models.base import Friction, RobotModel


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
    KS
        K_S (every joint) of the laws with pole-placement gains, by the rule of
        :mod:`symtdc.models.urdf.scenario` (a test recomputes it).
    """

    name: str
    urdf: str
    locked: tuple[str, ...]
    q_locked: tuple[float, ...]
    payload_frame: str | None
    Mbar: tuple[float, ...]
    description: str
    KS: float

    @property
    def observer(self) -> dict[str, Any]:
        """The scenario's observer gains (T, L1, L2, k1): the design for its joint count,
        :data:`symtdc.models.urdf.scenario.OBSERVER_BY_N`."""
        from symtdc.models.urdf.scenario import observer_for

        return observer_for(len(self.Mbar))


#: name, URDF, locked joints, their positions, payload frame, M̄, description, K_S
ROBOTS: dict[str, Robot] = {r[0]: Robot(*r) for r in (
    ("panda", "panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2"),
     (0.02, 0.02), "panda_hand_tcp", (0.0128, 0.0174, 0.0129, 0.0208, 0.00735, 0.0138, 0.00175),
     "Franka Emika Panda, 7 joints, fingers locked half open", 1.9),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", (), (), "tool0",
     (0.46, 0.137, 0.086, 0.0228, 0.152, 0.00839), "Universal Robots UR5, 6 joints", 5.0),
    ("ur10", "ur_description/urdf/ur10_robot.urdf", (), (), "tool0",
     (0.889, 0.272, 0.208, 0.00503, 0.0035, 0.00025), "Universal Robots UR10, 6 joints", 5.0),
    ("z1", "z1_description/urdf/z1.urdf", ("jointGripper",), (0.0,), "gripperMover",
     (0.00308, 0.00779, 0.00561, 0.00459, 0.00286, 0.000171),
     "Unitree Z1, 6 joints, gripper locked closed", 3.2),
    ("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf", (), (), None,
     (0.000295, 0.000274), "double pendulum, 2 revolute joints about x", 5.0),
)}  # fmt: skip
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
