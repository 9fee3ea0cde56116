"""Read a URDF with Pinocchio (the ``robots`` extra) and build the symbolic model."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.errors import ParameterError, SymtdcInputError, UnknownNameError
from symtdc.models.base import Friction, RobotModel
from symtdc.models.urdf.model import build_tree_model
from symtdc.models.urdf.tree import from_pinocchio
from symtdc.models.urdf.validate import check_mass_matrix, check_urdf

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
        first = _first_error(said()) or str(failure).strip().split("\n")[0]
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


def _first_error(text: str) -> str:
    """urdfdom's first message, without its source location."""
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("Error:"):
            return line[len("Error:") :].strip()
    return ""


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
