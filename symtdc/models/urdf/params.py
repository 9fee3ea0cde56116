"""The parameters theta of a URDF model: friction per joint, a payload, gravity.

The rigid bodies of the file are constants of the model (their inertias fold into the
expression graph); what a Monte Carlo study varies is in theta, laid out once here:

===========  =====  ==================================================================
field        size   meaning
===========  =====  ==================================================================
Fc           n      Coulomb friction per joint (N m or N); default: the URDF's friction
Fv           n      viscous friction per joint (N m s/rad); default: the URDF's damping
payload_m    1      payload mass (kg), default 0
payload_c    3      payload centre of mass in the payload frame (m)
payload_I    6      payload inertia about its centre of mass, frame axes (kg m^2),
                    entries xx, yy, zz, xy, xz, yz
g            1      gravitational acceleration (m/s^2) along the file's gravity direction
===========  =====  ==================================================================
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.layout import Field, Layout

#: names of theta for a URDF model, in order (sizes in :func:`urdf_layout`)
URDF_THETA_FIELDS: tuple[str, ...] = ("Fc", "Fv", "payload_m", "payload_c", "payload_I", "g")
#: blocks of one value
URDF_SCALARS: frozenset[str] = frozenset({"payload_m", "g"})


def urdf_layout(n: int) -> Layout:
    """Layout of theta of an n-joint URDF model (module docstring)."""
    return Layout(
        (
            Field("Fc", n, description="Coulomb friction per joint (N m)"),
            Field("Fv", n, description="viscous friction per joint (N m s/rad)"),
            Field("payload_m", 1, description="payload mass (kg)"),
            Field("payload_c", 3, description="payload centre of mass in its frame (m)"),
            Field("payload_I", 6, description="payload inertia about its CoM: xx yy zz xy xz yz"),
            Field("g", 1, description="gravitational acceleration (m/s^2)"),
        )
    )


def payload_inertia_matrix(I6: np.ndarray) -> np.ndarray:
    """3x3 inertia from (xx, yy, zz, xy, xz, yz)."""
    xx, yy, zz, xy, xz, yz = (float(x) for x in I6)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@dataclass(frozen=True)
class UrdfParams:
    """Values of theta for a URDF model, validated; the counterpart of ArmParams.

    Parameters
    ----------
    n
        Number of joints.
    values
        Named blocks, every field of :func:`urdf_layout`.
    """

    n: int
    values: Mapping[str, tuple[float, ...]]

    def __post_init__(self) -> None:
        lay = urdf_layout(self.n)
        unknown = sorted(set(self.values) - set(lay.names))
        missing = [k for k in lay.names if k not in self.values]
        if unknown or missing:
            raise UnknownNameError(
                f"URDF parameters: unknown {unknown}, missing {missing}; expected {list(lay.names)}"
            )
        clean: dict[str, tuple[float, ...]] = {}
        for f in lay.fields:
            arr = np.atleast_1d(np.asarray(self.values[f.name], dtype=float)).ravel()
            if arr.size != f.size:
                raise DimensionError(f"{f.name}: expected {f.size} values, got {arr.size}")
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"{f.name}: values must be finite, got {arr.tolist()}")
            clean[f.name] = tuple(float(x) for x in arr)
        for name in ("Fc", "Fv", "payload_m", "g"):
            if min(clean[name]) < 0:
                raise ParameterError(f"{name}: must be >= 0, got {list(clean[name])}")
        eig = np.linalg.eigvalsh(payload_inertia_matrix(np.array(clean["payload_I"])))
        if eig[0] < -1e-12 or eig.sum() - 2 * eig.max() < -1e-12:
            raise ParameterError(
                "payload_I: not a physical inertia (eigenvalues must be >= 0 and satisfy the "
                f"triangle inequality), eigenvalues {np.round(eig, 9).tolist()}"
            )
        object.__setattr__(self, "values", clean)

    @classmethod
    def from_theta(cls, n: int, theta: np.ndarray) -> UrdfParams:
        """Unpack a flat theta of :func:`urdf_layout`."""
        blocks = urdf_layout(n).unpack(np.asarray(theta, dtype=float))
        return cls(n, {k: tuple(np.ravel(v)) for k, v in blocks.items()})

    def __getattr__(self, name: str) -> object:
        # blocks read as attributes, like ArmParams (scalars as floats)
        values = self.__dict__.get("values", {})
        if name in values:
            return values[name][0] if name in URDF_SCALARS else values[name]
        raise AttributeError(f"'UrdfParams' object has no attribute {name!r}")

    def sizes(self) -> dict[str, int | None]:
        """Entries of each block by name; None for one value (payload_m, g)."""
        lay = urdf_layout(self.n)
        return {k: None if k in URDF_SCALARS else lay.field(k).size for k in lay.names}

    def pack(self) -> np.ndarray:
        """Flat theta."""
        return urdf_layout(self.n).pack(self.values)

    def replace(self, **changes: object) -> UrdfParams:
        """A copy with some blocks replaced (validated again)."""
        unknown = sorted(set(changes) - set(URDF_THETA_FIELDS))
        if unknown:
            raise UnknownNameError(
                f"unknown URDF parameter(s) {unknown}; expected {list(URDF_THETA_FIELDS)}"
            )
        vals = dict(self.values)
        vals.update({k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in changes.items()})
        return UrdfParams(self.n, vals)

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view."""
        return {k: list(v) for k, v in self.values.items()}
