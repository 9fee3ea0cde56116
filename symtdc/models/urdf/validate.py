"""Check a URDF in the file's own terms before Pinocchio reads it.

Pinocchio (through urdfdom) accepts files that mean nothing physically, or refuses them
with C++ messages about its own source lines: a mass of ``nan`` reads as a massless link,
a ``<mimic>`` element is dropped, a zero axis becomes an "unsupported joint type". This
module reads the XML with :mod:`xml.etree` and names what is wrong and where (the link or
joint, by its name in the file):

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

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.errors import ParameterError
from symtdc.models.urdf.params import payload_inertia_matrix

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


def _check_joint(joint: ET.Element, links: set[str], locked: set[str]) -> str:
    """Check one joint; returns its type."""
    name = joint.get("name")
    if not name:
        raise UrdfError("a <joint> has no name")
    where = f"joint {name!r}"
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
        try:
            _check_inertial(link, f"link {name!r}")
        except UrdfError as exc:
            raise UrdfError(f"{label}: {exc}") from None
    if not links:
        raise UrdfError(f"{label}: no <link>")
    locked = set(locked_joints)
    seen: set[str] = set()
    moving: list[str] = []
    for joint in root.findall("joint"):
        try:
            kind = _check_joint(joint, links, locked)
        except UrdfError as exc:
            raise UrdfError(f"{label}: {exc}") from None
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
    rng = np.random.default_rng(0)
    for q in (pin.neutral(model), _generic_q(model, rng)):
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


def _generic_q(model: Any, rng: np.random.Generator) -> np.ndarray:
    """A configuration away from the neutral one (continuous joints as cos, sin)."""
    import pinocchio as pin

    v = rng.uniform(-1.0, 1.0, model.nv)
    return np.asarray(pin.integrate(model, pin.neutral(model), v))
