"""The numeric kinematic tree the symbolic algorithms run on, read from a Pinocchio model.

Pinocchio parses the URDF (fixed joints merged into their parent body, locked joints
removed by ``buildReducedModel``); this module copies what the algorithms need into plain
numpy: per joint its parent, placement in the parent joint frame, motion subspace S and
the rigid inertia of its body, plus the named frames (for a payload) and the limits.

Nothing here imports Pinocchio at module level, so the algorithms and the tests of the
project's own URDFs can use a :class:`KinematicTree` built by hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from symtdc.errors import ParameterError

JointKind = Literal["revolute", "prismatic"]

#: Entries of placement rotations and translations within this of 0 or +-1 are snapped
#: to the exact value, so that the symbolic graph folds them (a URDF rpy of pi/2 gives
#: cos = 6e-17); the model changes by less than 1e-12 relative.
SNAP = 1e-12


def snap(x: np.ndarray) -> np.ndarray:
    """Round entries within :data:`SNAP` of 0, 1 or -1 to that value."""
    out = np.array(x, dtype=float, copy=True)
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < SNAP] = target
    return out


@dataclass(frozen=True)
class RigidInertia:
    """Inertia of a rigid body in its joint frame: mass m, first moment h = m c and the
    rotational inertia about the frame origin I_o = I_c - m [c]x^2 (linear in the
    parameters, so bodies add entry by entry)."""

    m: float
    h: np.ndarray
    Io: np.ndarray

    @classmethod
    def from_com(cls, mass: float, com: np.ndarray, I_com: np.ndarray) -> RigidInertia:
        """From mass, centre of mass c and inertia about c (all in the joint frame)."""
        c = np.asarray(com, dtype=float).reshape(3)
        cx = skew_np(c)
        return cls(float(mass), mass * c, np.asarray(I_com, dtype=float) - mass * cx @ cx)


def skew_np(p: np.ndarray) -> np.ndarray:
    """Cross-product matrix [p]x of a 3-vector."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


@dataclass(frozen=True)
class Joint:
    """One moving joint of a serial or branched tree (1 degree of freedom).

    Attributes
    ----------
    name
        Joint name from the URDF.
    parent
        Index of the parent joint (0-based), -1 for the fixed base.
    kind
        ``"revolute"`` (revolute or continuous) or ``"prismatic"``.
    axis
        Unit axis in the joint frame.
    R, p
        Placement of the joint frame in the parent joint frame at q = 0.
    inertia
        Rigid inertia of the body this joint moves (fixed children merged), joint frame.
    lower, upper, velocity, effort
        Limits from the URDF (``inf`` where it gives none, e.g. continuous joints).
    """

    name: str
    parent: int
    kind: JointKind
    axis: np.ndarray
    R: np.ndarray
    p: np.ndarray
    inertia: RigidInertia
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    effort: float = np.inf

    @property
    def S(self) -> np.ndarray:
        """Motion subspace (linear; angular), the convention of Pinocchio."""
        zero = np.zeros(3)
        return np.concatenate([zero, self.axis] if self.kind == "revolute" else [self.axis, zero])


@dataclass(frozen=True)
class Frame:
    """A named frame fixed to the body of joint ``joint`` at placement (R, p)."""

    name: str
    joint: int
    R: np.ndarray
    p: np.ndarray


@dataclass(frozen=True)
class KinematicTree:
    """A fixed-base tree of 1-DoF joints, in parent-before-child order."""

    name: str
    joints: tuple[Joint, ...]
    frames: tuple[Frame, ...]
    gravity_direction: np.ndarray
    gravity: float
    damping: np.ndarray
    friction: np.ndarray

    def __post_init__(self) -> None:
        for i, j in enumerate(self.joints):
            if not -1 <= j.parent < i:
                raise ParameterError(
                    f"joint {j.name!r}: parent index {j.parent} must come before joint {i}"
                )

    @property
    def n(self) -> int:
        """Number of moving joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in order."""
        return tuple(j.name for j in self.joints)

    def frame(self, name: str) -> Frame:
        """The frame called ``name``."""
        for fr in self.frames:
            if fr.name == name:
                return fr
        raise ParameterError(
            f"payload frame: no frame {name!r} in the model; frames are "
            f"{[f.name for f in self.frames]}"
        )

    def last_link_frame(self) -> Frame:
        """The body frame of the last joint (the payload's default place)."""
        last = self.n - 1
        own = Frame(self.joints[last].name, last, np.eye(3), np.zeros(3))
        return next((fr for fr in self.frames if fr.joint == last), own)


def _joint_kind(jmodel: Any, jdata: Any, q: np.ndarray) -> tuple[JointKind, np.ndarray]:
    """Kind and axis of a 1-DoF Pinocchio joint from its motion subspace."""
    S = np.asarray(jdata.S).reshape(6)
    lin, ang = S[:3], S[3:]
    if np.linalg.norm(ang) > 0.5 and np.linalg.norm(lin) < 1e-12:
        return "revolute", snap(ang / np.linalg.norm(ang))
    if np.linalg.norm(lin) > 0.5 and np.linalg.norm(ang) < 1e-12:
        return "prismatic", snap(lin / np.linalg.norm(lin))
    raise ParameterError(f"joint type {jmodel.shortname()} is not supported")


def from_pinocchio(model: Any, name: str) -> KinematicTree:
    """Copy a Pinocchio model (fixed base, 1-DoF joints) into a :class:`KinematicTree`.

    Revolute (any axis), continuous (Pinocchio's unbounded revolute, nq = 2, here one
    angle) and prismatic joints are accepted; any other joint type is an error.
    """
    joints: list[Joint] = []
    q0 = np.asarray(model.neutral() if hasattr(model, "neutral") else np.zeros(model.nq))
    for i in range(1, model.njoints):
        jm = model.joints[i]
        short = jm.shortname()
        if jm.nv != 1:
            raise ParameterError(
                f"joint {model.names[i]!r}: type {short} has {jm.nv} degrees of freedom; "
                "revolute, continuous, prismatic and fixed joints are supported (fixed base)"
            )
        jd = jm.createData()
        jm.calc(jd, q0)
        kind, axis = _joint_kind(jm, jd, q0)
        pl = model.jointPlacements[i]
        Y = model.inertias[i]
        v0 = jm.idx_v
        lo, hi = -np.inf, np.inf
        if jm.nq == 1:
            lo = float(model.lowerPositionLimit[jm.idx_q])
            hi = float(model.upperPositionLimit[jm.idx_q])
            if lo >= hi:  # URDF without limits (Pinocchio fills zeros)
                lo, hi = -np.inf, np.inf
        vel = float(model.velocityLimit[v0]) or np.inf
        eff = float(model.effortLimit[v0]) or np.inf
        joints.append(
            Joint(
                name=model.names[i],
                parent=int(model.parents[i]) - 1,
                kind=kind,
                axis=axis,
                R=snap(np.asarray(pl.rotation)),
                p=snap(np.asarray(pl.translation)),
                inertia=RigidInertia.from_com(Y.mass, np.asarray(Y.lever), np.asarray(Y.inertia)),
                lower=lo,
                upper=hi,
                velocity=vel,
                effort=eff,
            )
        )
    if not joints:
        raise ParameterError(f"{name}: no joint moves (revolute, continuous or prismatic)")
    frames = tuple(
        Frame(
            fr.name,
            int(fr.parentJoint) - 1,
            snap(np.asarray(fr.placement.rotation)),
            snap(np.asarray(fr.placement.translation)),
        )
        for fr in model.frames
        if int(fr.parentJoint) > 0 and str(fr.type) == "BODY"
    )
    grav = np.asarray(model.gravity.linear, dtype=float)
    g = float(np.linalg.norm(grav))
    return KinematicTree(
        name=name,
        joints=tuple(joints),
        frames=frames,
        gravity_direction=grav / g if g > 0 else np.array([0.0, 0.0, -1.0]),
        gravity=g,
        damping=np.asarray(model.damping, dtype=float).copy(),
        friction=np.asarray(model.friction, dtype=float).copy(),
    )
