"""Check a URDF in the file's own terms, read it with Pinocchio (the ``robots`` extra)
and build the symbolic model.

Pinocchio (through urdfdom) accepts files that mean nothing physically, or refuses them
with C++ messages about its own source lines: a mass of ``nan`` reads as a massless link,
a ``<mimic>`` element is dropped, a zero axis becomes an "unsupported joint type".
:func:`check_urdf` first reads the XML with :mod:`xml.etree` and names what is wrong and
where (the link or joint, by its name in the file):

- every ``<mass>`` is a finite number >= 0;
- every ``<inertia>`` is finite and, about the centre of mass, a physical inertia:
  positive semi-definite (a point mass has zero inertia) with principal moments that
  satisfy the triangle inequality, and zero when the mass is zero;
- every joint has a supported type (revolute, continuous, prismatic, fixed), a finite,
  non-zero axis, an existing parent and child link, and a ``<limit>`` where urdfdom
  needs one (revolute, prismatic);
- a ``<mimic>`` joint is refused unless it is locked (the model would treat it as an
  independent joint);
- at least one joint moves;
- ``<dynamics>`` damping and friction are finite and >= 0.

What needs the kinematics (whether every moving joint carries mass, so that the mass
matrix is invertible) is checked on the Pinocchio model, :func:`check_mass_matrix`.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from symtdc.errors import ParameterError, SymtdcInputError, UnknownNameError
from symtdc.models.base import Friction, JointLimits, RobotModel, friction_expr
from symtdc.models.lagrange import christoffel_coriolis
from symtdc.models.urdf.algorithms import aba, base_acceleration, bodies_of, crba, links, rnea
from symtdc.models.urdf.params import UrdfParams, payload_inertia_matrix, urdf_layout
from symtdc.models.urdf.tree import KinematicTree, from_pinocchio

INSTALL_HINT = "pip install 'symtdc[robots]' (brings pin and example-robot-data)"


class MissingExtraError(SymtdcInputError):
    """An optional dependency (an extra of the package) is not installed."""


def import_pinocchio() -> Any:
    """The ``pinocchio`` module, or a one-line :class:`MissingExtraError`."""
    try:
        import pinocchio
    except ImportError:
        raise MissingExtraError(
            f"URDF models need Pinocchio, which is not installed: {INSTALL_HINT}"
        ) from None
    return pinocchio


def load_pinocchio(
    path: str | Path, locked_joints: Sequence[str] = (), q_locked: Sequence[float] | None = None
) -> Any:
    """The Pinocchio model of a URDF (fixed base) with ``locked_joints`` frozen.

    Parameters
    ----------
    path
        URDF file.
    locked_joints
        Names of joints to freeze (e.g. the Panda's fingers).
    q_locked
        Their positions (rad or m), one per locked joint; default 0.
    """
    pin = import_pinocchio()
    p = Path(path)
    if p.is_dir():
        raise ParameterError(f"URDF {str(path)!r} is a directory, not a URDF file")
    if not p.is_file():
        raise ParameterError(f"URDF: no such file {str(path)!r}")
    locked = tuple(locked_joints)
    check_urdf(p, locked)
    with _quiet_stderr() as said:
        try:
            model = pin.buildModelFromUrdf(str(p))
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError on bad files
            model, failure = None, exc
    if model is None:
        # urdfdom's first message, without its source location
        lines = [ln.strip() for ln in said().splitlines()]
        errors = [ln[len("Error:") :].strip() for ln in lines if ln.startswith("Error:")]
        first = next(iter(errors), "") or str(failure).strip().split("\n")[0]
        raise ParameterError(f"URDF {str(path)!r}: Pinocchio cannot read it: {first}") from None
    if not locked:
        if q_locked is not None and len(q_locked):
            raise ParameterError("q_locked: given without locked_joints")
        check_mass_matrix(model, f"URDF {str(path)!r}")
        return model
    names = list(model.names)
    unknown = [j for j in locked if j not in names[1:]]
    if unknown:
        raise UnknownNameError(
            f"locked_joints: no joint(s) {unknown} in {p.name}; joints are {names[1:]}"
        )
    vals = np.zeros(len(locked)) if q_locked is None else np.asarray(q_locked, dtype=float)
    if vals.shape != (len(locked),):
        raise ParameterError(
            f"q_locked: expected {len(locked)} values (one per locked joint), got {vals.size}"
        )
    q_ref = pin.neutral(model)
    for name, val in zip(locked, vals, strict=True):
        jm = model.joints[model.getJointId(name)]
        if jm.nq == 2:  # continuous joint: (cos, sin)
            q_ref[jm.idx_q : jm.idx_q + 2] = (np.cos(val), np.sin(val))
        else:
            q_ref[jm.idx_q] = val
    ids = [model.getJointId(name) for name in locked]
    reduced = pin.buildReducedModel(model, ids, q_ref)
    check_mass_matrix(reduced, f"URDF {str(path)!r}")
    return reduced


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[Callable[[], str]]:
    """Send file descriptor 2 to a temporary file while urdfdom parses (its C++ code
    prints there); yields a function returning what was printed."""
    sys.stderr.flush()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        text: list[str] = []
        try:
            yield lambda: "".join(text)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text.append(tmp.read().decode("utf-8", "replace"))


def load_urdf(
    path: str | Path,
    locked_joints: Sequence[str] = (),
    q_locked: Sequence[float] | None = None,
    *,
    payload_frame: str | None = None,
    friction: Friction = "sign",
    friction_velocity: float = 1e-3,
    name: str | None = None,
) -> RobotModel:
    """Load a URDF as a symbolic :class:`~symtdc.models.base.RobotModel`.

    Parameters
    ----------
    path
        URDF file (revolute, continuous, prismatic and fixed joints; fixed base).
    locked_joints, q_locked
        Joints frozen at the given positions (default 0), see :func:`load_pinocchio`.
    payload_frame
        Frame that carries the payload of theta (default: the last link).
    friction, friction_velocity
        Friction law, see :func:`symtdc.models.base.friction_expr`.
    name
        Model name (default ``urdf:<file stem>``).

    Returns
    -------
    RobotModel
        With its own ``theta_layout`` (:func:`symtdc.models.urdf.params.urdf_layout`) and
        ``theta_default`` (the file's friction and damping, no payload, its gravity).
    """
    model = load_pinocchio(path, locked_joints, q_locked)
    label = name or f"urdf:{Path(path).stem}"
    tree = from_pinocchio(model, label)
    return build_tree_model(
        tree,
        label,
        payload_frame=payload_frame,
        friction=friction,
        friction_velocity=friction_velocity,
        source=str(path),
    )


def build_tree_model(
    tree: KinematicTree,
    name: str,
    *,
    payload_frame: str | None = None,
    friction: Friction = "sign",
    friction_velocity: float = 1e-3,
    source: str | None = None,
) -> RobotModel:
    """Build the model's Functions on ``tree`` (payload on ``payload_frame``, default the
    last link) by the recursive algorithms: M by CRBA, fd by ABA, id and the bias by
    RNEA, G by RNEA at rest.

    C(q, dq), which only the model check and the Ṁ − 2C identity need, is the Christoffel
    matrix of the CRBA's M (automatic differentiation of M; docs/robots.md): the dynamics
    never use it, they take C dq from the RNEA.
    """
    n = tree.n
    lay = urdf_layout(n)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    tau, ddq = ca.SX.sym("tau", n), ca.SX.sym("ddq", n)
    theta = ca.SX.sym("theta", lay.size)
    th = {k: theta[lay.slice(k)] for k in lay.names}
    frame = tree.last_link_frame() if payload_frame is None else tree.frame(payload_frame)
    bodies = bodies_of(tree, th, frame)
    L = links(tree, q)
    a0 = base_acceleration(th["g"], tree.gravity_direction)
    f = friction_expr(dq, th["Fc"], th["Fv"], friction, friction_velocity)
    M = crba(tree, L, bodies)
    G = rnea(tree, L, bodies, None, None, a0)
    b = rnea(tree, L, bodies, dq, None, a0)
    tau_id = rnea(tree, L, bodies, dq, ddq, a0) + f
    ddq_fd = aba(tree, L, bodies, dq, tau - f, a0)
    C = christoffel_coriolis(M, q, dq)
    pre = re.sub(r"\W", "_", name) + "_"  # a C identifier: urdf:arm.urdf -> urdf_arm_urdf_
    nominal = UrdfParams(
        n,
        {
            "Fc": tuple(tree.friction),
            "Fv": tuple(tree.damping),
            "payload_m": (0.0,),
            "payload_c": (0.0, 0.0, 0.0),
            "payload_I": (0.0,) * 6,
            "g": (tree.gravity,),
        },
    ).pack()
    js = tree.joints
    fd_args = [q, dq, tau, theta], [ca.cse(ddq_fd)], ["q", "dq", "tau", "theta"], ["ddq"]
    return RobotModel(
        name=name,
        n=n,
        friction=friction,
        friction_velocity=float(friction_velocity),
        M=ca.Function(pre + "M", [q, theta], [ca.cse(M)], ["q", "theta"], ["M"]),
        C=ca.Function(pre + "C", [q, dq, theta], [C], ["q", "dq", "theta"], ["C"]),
        G=ca.Function(pre + "G", [q, theta], [ca.cse(G)], ["q", "theta"], ["G"]),
        f=ca.Function(pre + "f", [dq, theta], [f], ["dq", "theta"], ["f"]),
        fd=ca.Function(pre + "fd", *fd_args),
        fd_call=ca.Function(pre + "fd_call", *fd_args, {"never_inline": True}),
        id=ca.Function(
            pre + "id", [q, dq, ddq, theta], [ca.cse(tau_id)], ["q", "dq", "ddq", "theta"], ["tau"]
        ),
        bias=ca.Function(pre + "bias", [q, dq, theta], [ca.cse(b)], ["q", "dq", "theta"], ["b"]),
        layout=lay,
        nominal=tuple(float(x) for x in nominal),
        joint_names=tree.joint_names,
        limits=JointLimits(
            lower=tuple(j.lower for j in js),
            upper=tuple(j.upper for j in js),
            velocity=tuple(j.velocity for j in js),
            effort=tuple(j.effort for j in js),
        ),
        source=source,
    )


#: joint types the symbolic model supports (fixed joints are merged into their parent)
SUPPORTED_JOINTS: tuple[str, ...] = ("revolute", "continuous", "prismatic", "fixed")
#: the types urdfdom knows besides those
OTHER_URDF_JOINTS: tuple[str, ...] = ("floating", "planar")
#: relative tolerance of the inertia checks (files round their inertias to a few digits)
INERTIA_RTOL = 1e-6


class UrdfError(ParameterError):
    """A URDF file that is malformed or means nothing physically (CLI exit code 2)."""


def _numbers(text: str | None, count: int, what: str) -> list[float]:
    parts = (text or "").split()
    if len(parts) != count:
        raise UrdfError(f"{what}: expected {count} number(s), got {text!r}")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise UrdfError(f"{what}: expected {count} number(s), got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise UrdfError(f"{what}: values must be finite, got {text!r}")
    return vals


def _attr(el: ET.Element, key: str, what: str, default: str | None = None) -> float:
    text = el.get(key, default)
    if text is None:
        raise UrdfError(f"{what}: attribute {key!r} is missing")
    return _numbers(text, 1, f"{what} {key}")[0]


def _check_origin(el: ET.Element, what: str) -> None:
    origin = el.find("origin")
    if origin is not None:
        for key in ("xyz", "rpy"):
            _numbers(origin.get(key, "0 0 0"), 3, f"{what} {key}")


def _check_inertial(link: ET.Element, where: str) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass_el = inertial.find("mass")
    mass = 0.0 if mass_el is None else _attr(mass_el, "value", f"{where} <mass>")
    if mass < 0:
        raise UrdfError(f"{where}: mass must be >= 0, got {mass:g}")
    _check_origin(inertial, f"{where} <inertial><origin>")
    inertia = inertial.find("inertia")
    if inertia is None:
        return
    keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
    I6 = np.array([_attr(inertia, k, f"{where} <inertia>", "0") for k in keys])
    eig = np.linalg.eigvalsh(payload_inertia_matrix(I6))
    tol = INERTIA_RTOL * max(float(np.abs(eig).max()), 1e-300)
    if eig[0] < -tol:
        raise UrdfError(
            f"{where}: inertia is not positive semi-definite (principal moments {_fmt(eig)} kg m^2)"
        )
    if eig.sum() - 2 * eig.max() < -tol:
        raise UrdfError(
            f"{where}: inertia violates the triangle inequality (principal moments "
            f"{_fmt(eig)} kg m^2: the largest exceeds the sum of the other two)"
        )
    if mass == 0 and eig.max() > 0:
        raise UrdfError(
            f"{where}: zero mass but a non-zero inertia (principal moments {_fmt(eig)})"
        )


def _fmt(eig: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in eig) + "]"


def _check_joint(joint: ET.Element, links: set[str], locked: set[str], label: str) -> str:
    """Check one joint of the file ``label``; returns its type."""
    name = joint.get("name")
    if not name:
        raise UrdfError(f"{label}: a <joint> has no name")
    where = f"{label}: joint {name!r}"
    kind = joint.get("type", "")
    if kind not in SUPPORTED_JOINTS:
        if kind in OTHER_URDF_JOINTS:
            raise UrdfError(
                f"{where}: type {kind!r} is not supported; supported types are "
                f"{list(SUPPORTED_JOINTS)} (fixed base)"
            )
        raise UrdfError(f"{where}: unknown type {kind!r}; expected one of {list(SUPPORTED_JOINTS)}")
    for tag in ("parent", "child"):
        el = joint.find(tag)
        link = None if el is None else el.get("link")
        if not link:
            raise UrdfError(f"{where}: no <{tag} link=...>")
        if link not in links:
            raise UrdfError(f"{where}: {tag} link {link!r} is not a <link> of the file")
    _check_origin(joint, f"{where} <origin>")
    if kind == "fixed":
        return kind
    axis_el = joint.find("axis")
    axis = [1.0, 0.0, 0.0] if axis_el is None else _numbers(axis_el.get("xyz"), 3, f"{where} axis")
    if math.hypot(*axis) < 1e-9:
        raise UrdfError(f"{where}: axis {axis} is zero; give a direction")
    limit = joint.find("limit")
    if limit is None and kind in ("revolute", "prismatic"):
        raise UrdfError(f"{where}: a {kind} joint needs a <limit> (effort, velocity, lower, upper)")
    if limit is not None:
        lower = _attr(limit, "lower", f"{where} <limit>", "0")
        upper = _attr(limit, "upper", f"{where} <limit>", "0")
        for key in ("effort", "velocity"):
            if _attr(limit, key, f"{where} <limit>", "0") < 0:
                raise UrdfError(f"{where} <limit>: {key} must be >= 0")
        if kind != "continuous" and lower > upper:
            raise UrdfError(f"{where} <limit>: lower {lower:g} is above upper {upper:g}")
    dyn = joint.find("dynamics")
    if dyn is not None:
        for key in ("damping", "friction"):
            if _attr(dyn, key, f"{where} <dynamics>", "0") < 0:
                raise UrdfError(f"{where} <dynamics>: {key} must be >= 0")
    mimic = joint.find("mimic")
    if mimic is not None and name not in locked:
        raise UrdfError(
            f"{where}: <mimic> (of joint {mimic.get('joint')!r}) is not supported: the model "
            "would move it as an independent joint; remove the element or lock the joint"
        )
    return kind


def check_urdf(path: str | Path, locked_joints: Sequence[str] = ()) -> None:
    """Check a URDF file (module docstring); raises :class:`UrdfError` naming the place.

    Parameters
    ----------
    path
        The file.
    locked_joints
        Joints that will be frozen (they may be mimic joints, and do not count as moving).
    """
    label = f"URDF {str(path)!r}"
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise UrdfError(f"{label}: not well-formed XML: {exc}") from None
    except UnicodeDecodeError:
        raise UrdfError(f"{label}: not a text (XML) file") from None
    if root.tag != "robot":
        raise UrdfError(f"{label}: the root element is <{root.tag}>, expected <robot>")
    links: set[str] = set()
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise UrdfError(f"{label}: a <link> has no name")
        if name in links:
            raise UrdfError(f"{label}: link {name!r} is declared twice")
        links.add(name)
        _check_inertial(link, f"{label}: link {name!r}")
    if not links:
        raise UrdfError(f"{label}: no <link>")
    locked = set(locked_joints)
    seen: set[str] = set()
    moving: list[str] = []
    for joint in root.findall("joint"):
        kind = _check_joint(joint, links, locked, label)
        name = joint.get("name", "")
        if name in seen:
            raise UrdfError(f"{label}: joint {name!r} is declared twice")
        seen.add(name)
        if kind != "fixed" and name not in locked:
            moving.append(name)
    if not moving:
        fixed = sorted(seen - locked)
        raise UrdfError(
            f"{label}: no joint moves (revolute, continuous or prismatic)"
            + (f"; joints {fixed} are fixed" if fixed else "")
            + (f", {sorted(locked)} locked" if locked else "")
        )


def check_mass_matrix(model: Any, label: str) -> None:
    """Refuse a Pinocchio model whose mass matrix is singular, naming the joint.

    A moving joint whose carried links have no mass (or, for a revolute joint, no inertia
    about its axis) has a zero diagonal entry of M(q); the check runs at the neutral
    position and at a second, generic one.
    """
    import pinocchio as pin

    data = model.createData()
    v = np.random.default_rng(0).uniform(-1.0, 1.0, model.nv)  # away from neutral
    for q in (pin.neutral(model), pin.integrate(model, pin.neutral(model), v)):
        M = np.asarray(pin.crba(model, data, q))
        M = 0.5 * (M + M.T)
        scale = max(float(np.abs(np.diag(M)).max()), 0.0)
        for i in range(1, model.njoints):
            v = model.joints[i].idx_v
            if M[v, v] <= 1e-12 * max(scale, 1.0):
                raise UrdfError(
                    f"{label}: joint {model.names[i]!r} moves no mass (the links it carries "
                    "have zero mass, or no inertia about its axis), so the mass matrix is "
                    "singular; give them <inertial> values"
                )
        eig = np.linalg.eigvalsh(M)
        if not eig[0] > 1e-12 * max(scale, 1.0):
            raise UrdfError(
                f"{label}: the mass matrix is singular (smallest eigenvalue {eig[0]:.3g}); "
                "the joints move masses that do not span their motion"
            )
