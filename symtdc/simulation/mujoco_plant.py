"""MuJoCo as the plant: the same URDF (or an MJCF file), compiled by MuJoCo itself.

:func:`build_mujoco_model` makes an ``MjModel`` that is the plant symtdc's own model
describes, with every convention in which MuJoCo's URDF import differs matched
(docs/mujoco.md, "Conventions matched"):

* the URDF's ``<visual>`` and ``<collision>`` elements are dropped unless contacts are
  kept, and ``<mujoco><compiler fusestatic="false" inertiafromgeom="false"
  balanceinertia="false" discardvisual="true"/></mujoco>`` is added: bodies joined by
  fixed joints stay bodies (the payload frame is one), and masses and inertias are the
  file's ``<inertial>`` exactly;
* locked joints (the Panda's fingers, :data:`~symtdc.models.urdf.robots.ROBOTS`) are
  removed and their child bodies placed at ``q_locked``, as Pinocchio's reduced model;
* joint damping is theta's ``Fv`` (the file's ``<dynamics damping>``), joint friction
  loss theta's ``Fc`` (``<dynamics friction>``, MuJoCo's dry friction, not sign(dq)),
  armature 0; gravity theta's ``g`` along -z; a payload of theta on the payload body;
* joint limits and springs are off (symtdc's plant has neither), actuators are off
  (the torque goes into ``qfrc_applied``), contacts are off unless asked for, and
  MuJoCo's automatic reset of a diverged state is off (the run's divergence check sees
  the state as it is).

Then the unmodeled dynamics of :data:`~symtdc.simulation.plant.UNMODELED` are
added. The MuJoCo joints are matched to the controller's by name.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.errors import ParameterError, UnknownNameError
from symtdc.models.urdf.params import payload_inertia_matrix
from symtdc.simulation.plant import (
    MUJOCO_INTEGRATORS,
    PlantOptions,
    require_mujoco,
    unmodeled_kind,
)

#: the compiler settings added to a URDF (module docstring)
URDF_COMPILER: dict[str, str] = {
    "fusestatic": "false",
    "inertiafromgeom": "false",
    "balanceinertia": "false",
    "discardvisual": "true",
    "boundmass": "0",
    "boundinertia": "0",
}


@dataclass(frozen=True)
class PlantSource:
    """Where the MuJoCo plant comes from and what it must match.

    Parameters
    ----------
    urdf
        The URDF of the controller's model.
    joint_names
        The controller's joints, in its order.
    locked, q_locked
        Joints frozen at positions (the robot table's).
    payload_body
        Body that carries theta's payload and ``--unmodeled payload``; None: the child
        body of the last joint.
    mjcf
        An MJCF file that replaces the URDF as the plant.
    """

    urdf: str
    joint_names: tuple[str, ...]
    locked: tuple[str, ...] = ()
    q_locked: tuple[float, ...] = ()
    payload_body: str | None = None
    mjcf: str | None = None


def urdf_text(path: str | Path, contacts: bool) -> str:
    """The URDF at ``path`` as MuJoCo should read it (module docstring); with
    ``contacts`` its collision meshes are kept, ``package://`` paths resolved against
    the robot data folder."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ParameterError(f"URDF {str(path)!r}: cannot read it: {exc}") from None
    for link in root.findall("link"):
        for tag in ("visual",) if contacts else ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    if contacts:
        _resolve_meshes(root, Path(path))
    for old in root.findall("mujoco"):
        root.remove(old)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", dict(URDF_COMPILER))
    return ET.tostring(root, encoding="unicode")


def _resolve_meshes(root: ET.Element, path: Path) -> None:
    """Mesh file names of the collision geometry as absolute paths: ``package://PKG/REL``
    in the installed example-robot-data for that package, else in the nearest folder
    called PKG above the URDF (or holding one); a relative name beside the URDF."""
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            pkg, _, rel = name[len("package://") :].partition("/")
            if pkg == "example-robot-data":
                from symtdc.models.urdf.robots import robot_data_dir

                mesh.set("filename", str(robot_data_dir().parent / rel))
                continue
            base = path.parent
            while base != base.parent and base.name != pkg and not (base / pkg).is_dir():
                base = base.parent
            mesh.set("filename", str(base / rel if base.name == pkg else base / pkg / rel))
        elif not Path(name).is_absolute():
            mesh.set("filename", str(path.parent / name))


def _spec(source: PlantSource, options: PlantOptions) -> Any:
    mujoco = require_mujoco()
    if source.mjcf is not None:
        p = Path(source.mjcf)
        if not p.is_file():
            raise ParameterError(f"--mjcf: no such file {str(p)!r}")
        try:
            return mujoco.MjSpec.from_file(str(p))  # type: ignore[attr-defined]
        except Exception as exc:  # MuJoCo raises ValueError on a bad file
            raise ParameterError(f"--mjcf {str(p)!r}: MuJoCo cannot read it: {exc}") from None
    try:
        return mujoco.MjSpec.from_string(urdf_text(source.urdf, options.contacts))  # type: ignore[attr-defined]
    except ValueError as exc:
        raise ParameterError(f"URDF {source.urdf!r}: MuJoCo cannot read it: {exc}") from None


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by the (not necessarily unit) quaternion ``quat`` (w, x, y, z)."""
    out = np.empty(3)
    require_mujoco().mju_rotVecQuat(out, v, quat / np.linalg.norm(quat))
    return out


def _lock(spec: Any, joint: Any, value: float) -> None:
    """Remove a 1-DoF joint, its body placed as the joint at ``value`` would place it."""
    mujoco = require_mujoco()
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    pos, quat = np.asarray(body.pos, dtype=float), np.asarray(body.quat, dtype=float)
    if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:  # type: ignore[attr-defined]
        body.pos = pos + _rotate(quat, axis * value)
    elif joint.type == mujoco.mjtJoint.mjJNT_HINGE:  # type: ignore[attr-defined]
        anchor = np.asarray(joint.pos, dtype=float)
        rot = np.concatenate([[np.cos(value / 2)], np.sin(value / 2) * axis])
        body.pos = pos + _rotate(quat, anchor - _rotate(rot, anchor))
        product = np.empty(4)
        mujoco.mju_mulQuat(product, quat, rot)
        body.quat = product
    else:
        raise ParameterError(f"locked joint {joint.name!r}: only hinge and slide joints lock")
    spec.delete(joint)


def _payload(spec: Any, body_name: str, mass: float, com: Any, I6: Any, label: str) -> None:
    body = spec.body(body_name)
    if body is None:
        names = [b.name for b in spec.bodies if b.name]
        raise UnknownNameError(f"{label}: no MuJoCo body {body_name!r}; bodies are {names}")
    child = body.add_body(name=f"symtdc_{label}_{body_name}")
    child.pos = [0.0, 0.0, 0.0]
    child.quat = [1.0, 0.0, 0.0, 0.0]
    child.ipos = [float(x) for x in com]
    child.iquat = [1.0, 0.0, 0.0, 0.0]
    child.mass = mass
    child.explicitinertial = True
    w, V = np.linalg.eigh(payload_inertia_matrix(np.asarray(I6, dtype=float)))
    if w.max() <= 0:  # a point mass: MuJoCo's diagonal inertia may be 0, its full one not
        child.inertia = [0.0, 0.0, 0.0]
        return
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    child.inertia = np.maximum(w, 0.0)
    iquat = np.empty(4)
    require_mujoco().mju_mat2Quat(iquat, V.ravel())
    child.iquat = iquat


def build_mujoco_model(
    source: PlantSource,
    theta: Mapping[str, Sequence[float]] | None,
    options: PlantOptions,
    h: float,
    rk_substeps: int,
) -> tuple[Any, np.ndarray, np.ndarray]:
    """The ``MjModel`` of the plant (module docstring), and the qpos and qvel addresses
    of the controller's joints, in its order.

    Parameters
    ----------
    source
        The files and the joints to match.
    theta
        The plant parameters by block (a URDF model's :class:`UrdfParams.values`):
        Fc, Fv, payload_m, payload_c, payload_I, g. Not used with an MJCF file, whose
        own values stand.
    options
        Integrator, timestep, contacts and the unmodeled dynamics.
    h, rk_substeps
        The sample time and the RK4 substeps of symtdc's plant (default timestep h /
        substeps).
    """
    mujoco = require_mujoco()
    spec = _spec(source, options)
    joints = {j.name: j for j in spec.joints}
    for name, value in zip(source.locked, source.q_locked, strict=True):
        if name in joints:
            _lock(spec, joints.pop(name), value)
    for eq in list(spec.equalities):  # a URDF <mimic> of a locked joint
        if eq.name1 in source.locked or eq.name2 in source.locked:
            spec.delete(eq)
    missing = [j for j in source.joint_names if j not in joints]
    extra = [j for j in joints if j not in source.joint_names]
    if missing or extra:
        raise ParameterError(
            f"MuJoCo plant: its joints {list(joints)} are not the controller's "
            f"{list(source.joint_names)} (missing {missing}, not in the controller {extra})"
        )
    n = len(source.joint_names)
    ordered = [joints[name] for name in source.joint_names]
    for j in ordered:
        if source.mjcf is None:
            j.limited = mujoco.mjtLimited.mjLIMITED_FALSE  # type: ignore[attr-defined]
            j.stiffness = np.zeros_like(np.asarray(j.stiffness, dtype=float))
            j.armature = 0.0
    payload_body = source.payload_body or ordered[-1].parent.name
    if theta is not None and source.mjcf is None:
        for i, j in enumerate(ordered):
            damping = np.zeros_like(np.asarray(j.damping, dtype=float))
            damping[0] = theta["Fv"][i]
            j.damping = damping
            j.frictionloss = theta["Fc"][i]
        spec.option.gravity = [0.0, 0.0, -float(theta["g"][0])]
        if theta["payload_m"][0] > 0:
            _payload(
                spec, payload_body, float(theta["payload_m"][0]), theta["payload_c"],
                theta["payload_I"], "payload",
            )  # fmt: skip
    for key, vals in options.unmodeled.items():
        term, body = unmodeled_kind(key)
        if term.name == "payload":
            _payload(spec, body or payload_body, vals[0], (0, 0, 0), (0,) * 6, "unmodeled")
            continue
        per = np.broadcast_to(np.asarray(vals, dtype=float), (n,))
        for j, x in zip(ordered, per, strict=True):
            if term.name == "damping":
                d = np.asarray(j.damping, dtype=float).copy()
                d[0] += x
                j.damping = d
            elif term.name == "armature":
                j.armature = float(j.armature) + x
            else:
                j.frictionloss = float(j.frictionloss) + x
    substeps = options.substeps(h, rk_substeps)
    spec.option.timestep = h / substeps
    spec.option.integrator = getattr(
        mujoco.mjtIntegrator, MUJOCO_INTEGRATORS[options.mujoco_integrator]
    )  # type: ignore[attr-defined]
    flags = mujoco.mjtDisableBit  # type: ignore[attr-defined]
    off = int(flags.mjDSBL_ACTUATION) | int(flags.mjDSBL_AUTORESET)
    if source.mjcf is None:
        off |= int(flags.mjDSBL_LIMIT) | int(flags.mjDSBL_SPRING)
    if not options.contacts:
        off |= int(flags.mjDSBL_CONTACT)
    spec.option.disableflags = int(spec.option.disableflags) | off
    try:
        m = spec.compile()
    except ValueError as exc:
        text = " ".join(str(exc).split())
        if "mass and inertia of moving bodies" in text:
            text += (
                " (MuJoCo needs mass and rotational inertia on every moving body; a "
                "point-mass link, as in a file with zero <inertia>, cannot be its plant)"
            )
        raise ParameterError(f"MuJoCo plant: MuJoCo cannot compile it: {text}") from None
    if m.nv != n or m.nq != n:
        raise ParameterError(
            f"MuJoCo plant: {m.nq} positions and {m.nv} velocities, the controller has {n} "
            "joints (free or ball joints are not supported)"
        )
    qadr = np.array([m.joint(name).qposadr[0] for name in source.joint_names], dtype=np.intp)
    vadr = np.array([m.joint(name).dofadr[0] for name in source.joint_names], dtype=np.intp)
    return m, qadr, vadr
