"""Which plant a run integrates: symtdc's own, or MuJoCo (the ``mujoco`` extra).

:class:`PlantOptions` is one field of :class:`~symtdc.experiment.Experiment`; its
fields are the ``--plant``, ``--mjcf``, ``--mujoco-integrator``, ``--mujoco-timestep``,
``--contacts`` and ``--unmodeled`` options of ``simulate``, ``sweep`` and ``tune``.
The MuJoCo plant itself is :mod:`symtdc.simulation.mujoco_plant` (docs/mujoco.md).

The unmodeled dynamics, declared once in :data:`UNMODELED`, are what the MuJoCo plant
adds to the model the controller was built for:

==================  =====  ======================================================
name                size   meaning
==================  =====  ======================================================
``damping``         1 | n  viscous joint damping added (N m s/rad)
``armature``        1 | n  rotor inertia added to each joint (kg m^2)
``frictionloss``    1 | n  MuJoCo's dry friction added to each joint (N m)
``payload``         1      point mass (kg) at the origin of the robot's payload frame
``payload@BODY``    1      point mass (kg) at the origin of the MuJoCo body BODY
==================  =====  ======================================================

Nothing here imports numpy, CasADi or MuJoCo (start-up time of the CLI).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from symtdc.errors import ParameterError, UnknownNameError
from symtdc.options import option

PlantName = Literal["symtdc", "mujoco"]
PLANTS: tuple[str, ...] = ("symtdc", "mujoco")
#: MuJoCo integrators by our name -> the name of its ``mjtIntegrator`` member
MUJOCO_INTEGRATORS: dict[str, str] = {
    "rk4": "mjINT_RK4",
    "euler": "mjINT_EULER",
    "implicit": "mjINT_IMPLICIT",
    "implicitfast": "mjINT_IMPLICITFAST",
}
#: what ``pip`` installs for ``--plant mujoco``
MUJOCO_INSTALL_HINT = "pip install 'symtdc[mujoco]'"


@dataclass(frozen=True)
class UnmodeledTerm:
    """One kind of dynamics the MuJoCo plant adds (module docstring).

    Parameters
    ----------
    name
        The ``--unmodeled`` name.
    per_joint
        One value for every joint, or one per joint; else one value.
    unit
        Its unit.
    description
        What it adds.
    """

    name: str
    per_joint: bool
    unit: str
    description: str


#: The unmodeled dynamics by name (``payload@BODY`` is ``payload`` on another body).
UNMODELED: dict[str, UnmodeledTerm] = {
    t.name: t
    for t in (
        UnmodeledTerm("damping", True, "N m s/rad", "viscous joint damping added"),
        UnmodeledTerm("armature", True, "kg m^2", "rotor inertia added to the joint"),
        UnmodeledTerm("frictionloss", True, "N m", "MuJoCo dry friction added to the joint"),
        UnmodeledTerm(
            "payload",
            False,
            "kg",
            "point mass at the robot's payload frame (payload@BODY: at MuJoCo body BODY)",
        ),
    )
}


def unmodeled_kind(name: str) -> tuple[UnmodeledTerm, str | None]:
    """The term of an ``--unmodeled`` name and its body (``payload@BODY``), or a one-line
    :class:`UnknownNameError`."""
    head, at, body = name.partition("@")
    term = UNMODELED.get(head)
    if term is None or (at and (head != "payload" or not body)):
        raise UnknownNameError(
            f"--unmodeled {name}: unknown name; expected one of {list(UNMODELED)} or payload@BODY"
        )
    return term, (body if at else None)


def check_unmodeled(values: Mapping[str, Sequence[float]], n: int | None = None) -> None:
    """Refuse unknown names, negative or non-finite values, and (given the joint count
    ``n``) a per-joint term with neither 1 nor n values."""
    payloads = [k for k in values if k.partition("@")[0] == "payload"]
    if len(payloads) > 1:
        raise ParameterError(f"--unmodeled: one payload only, got {payloads}")
    for name, vals in values.items():
        term, _ = unmodeled_kind(name)
        vals = tuple(vals)
        if not vals or not all(math.isfinite(x) and x >= 0 for x in vals):
            raise ParameterError(
                f"--unmodeled {name}: expected finite values >= 0 ({term.unit}), got {list(vals)}"
            )
        if not term.per_joint and len(vals) != 1:
            raise ParameterError(f"--unmodeled {name}: expected one value, got {len(vals)}")
        if term.per_joint and n is not None and len(vals) not in (1, n):
            raise ParameterError(
                f"--unmodeled {name}: expected 1 or {n} values (one per joint), got {len(vals)}"
            )


@dataclass(frozen=True)
class PlantOptions:
    """The plant of a run.

    Parameters
    ----------
    name
        ``"symtdc"`` (the CasADi plant of :mod:`symtdc.simulation.plant`) or ``"mujoco"``.
    mjcf
        An MJCF file for the MuJoCo plant instead of the controller's URDF.
    mujoco_integrator
        MuJoCo's integrator (:data:`MUJOCO_INTEGRATORS`).
    mujoco_timestep
        MuJoCo's timestep (s); None takes h / substeps, symtdc's own RK4 step.
    contacts
        Keep MuJoCo's contacts (off by default: the arm moves in free space).
    unmodeled
        Dynamics added to the MuJoCo plant only (module docstring), by name.
    """

    name: PlantName = option(
        "symtdc",
        flag="--plant",
        choices=PLANTS,
        help="plant: 'symtdc' the CasADi model the controller was built on, 'mujoco' "
        f"MuJoCo from the same URDF or --mjcf ({MUJOCO_INSTALL_HINT}; docs/mujoco.md)",
    )
    mjcf: str | None = option(
        None, metavar="PATH", help="with --plant mujoco: an MJCF file as the plant"
    )
    mujoco_integrator: str = option(
        "rk4", choices=tuple(MUJOCO_INTEGRATORS), help="with --plant mujoco: MuJoCo's integrator"
    )
    mujoco_timestep: float | None = option(
        None,
        type=float,
        help="with --plant mujoco: MuJoCo's timestep (s), a whole fraction of h; "
        "default h / --substeps",
    )
    contacts: bool = option(
        False, kind="switch", help="with --plant mujoco: keep MuJoCo's contacts (off by default)"
    )
    unmodeled: Mapping[str, Sequence[float]] = option(
        factory=dict,
        flag="--unmodeled",
        kind="sets",
        metavar="NAME=VALUES",
        help="with --plant mujoco: dynamics the controller does not know, added to the "
        "plant: damping (N m s/rad), armature (kg m^2), frictionloss (N m), one value or "
        "one per joint; payload (kg) at the payload frame, or payload@BODY; repeatable",
    )

    def __post_init__(self) -> None:
        if self.name not in PLANTS:
            raise UnknownNameError(
                f"plant (--plant): unknown name {self.name!r}; expected {PLANTS}"
            )
        if self.mujoco_integrator not in MUJOCO_INTEGRATORS:
            raise UnknownNameError(
                f"mujoco integrator (--mujoco-integrator): unknown name "
                f"{self.mujoco_integrator!r}; expected one of {list(MUJOCO_INTEGRATORS)}"
            )
        if self.mujoco_timestep is not None and not (
            math.isfinite(self.mujoco_timestep) and self.mujoco_timestep > 0
        ):
            raise ParameterError(
                f"mujoco timestep (--mujoco-timestep): expected a number > 0, got "
                f"{self.mujoco_timestep!r}"
            )
        try:
            clean = {str(k): tuple(float(x) for x in v) for k, v in self.unmodeled.items()}
        except (TypeError, ValueError):
            raise ParameterError(
                f"unmodeled (--unmodeled): expected NAME -> numbers, got {self.unmodeled!r}"
            ) from None
        object.__setattr__(self, "unmodeled", clean)
        check_unmodeled(self.unmodeled)
        if self.name == "symtdc":
            given = [
                flag
                for flag, bad in (
                    ("--mjcf", self.mjcf is not None),
                    ("--mujoco-integrator", self.mujoco_integrator != "rk4"),
                    ("--mujoco-timestep", self.mujoco_timestep is not None),
                    ("--contacts", self.contacts),
                    ("--unmodeled", bool(self.unmodeled)),
                )
                if bad
            ]
            if given:
                raise ParameterError(f"{', '.join(given)}: apply with --plant mujoco only")

    @property
    def mujoco(self) -> bool:
        """Whether the plant is MuJoCo."""
        return self.name == "mujoco"

    def substeps(self, h: float, rk_substeps: int) -> int:
        """MuJoCo steps per sample h: h / timestep, a whole number (default the RK4
        substeps of symtdc's plant)."""
        if self.mujoco_timestep is None:
            return rk_substeps
        ratio = h / self.mujoco_timestep
        k = round(ratio)
        if k < 1 or abs(ratio - k) > 1e-9 * ratio:
            raise ParameterError(
                f"mujoco timestep (--mujoco-timestep): h = {h:g} s must be a whole number of "
                f"timesteps, got {self.mujoco_timestep:g} s (h / timestep = {ratio:.6g})"
            )
        return k

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view."""
        return {
            "name": self.name,
            "mjcf": self.mjcf,
            "mujoco_integrator": self.mujoco_integrator,
            "mujoco_timestep": self.mujoco_timestep,
            "contacts": self.contacts,
            "unmodeled": {k: list(v) for k, v in self.unmodeled.items()},
        }


def require_mujoco() -> object:
    """The ``mujoco`` module, or a one-line error naming the install command."""
    from symtdc.models.urdf.load import MissingExtraError

    try:
        import mujoco
    except ImportError:
        raise MissingExtraError(
            f"--plant mujoco needs MuJoCo, which is not installed: {MUJOCO_INSTALL_HINT}"
        ) from None
    return mujoco
