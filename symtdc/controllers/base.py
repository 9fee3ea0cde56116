"""The controller contract shared by the simulator, the LMI tools and the C generator.

A controller is a discrete-time system sampled at h::

    step(z, y, r, p) -> (tau, z_next)

* ``z``: all of its memory (delayed torques, past positions, observer states, ...);
* ``y``: what it measures, drawn from the sensor vocabulary :data:`SENSOR_SIGNALS`;
* ``r``: the reference (q_d, dq_d, ddq_d);
* ``p``: the gains as a flat vector packed from a frozen :class:`Gains` dataclass.

Each of z, y, r and p has a named :class:`~symtdc.layout.Layout`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from symtdc._outputs import record
from symtdc.errors import DimensionError, UnknownNameError
from symtdc.layout import Field, Layout
from symtdc.signals import SENSOR_SIGNALS


def reference_layout(n: int) -> Layout:
    """Layout of r: desired position, velocity and acceleration."""
    return Layout(
        (
            Field("qd", n, description="desired position (rad)"),
            Field("dqd", n, description="desired velocity (rad/s)"),
            Field("ddqd", n, description="desired acceleration (rad/s^2)"),
        )
    )


class Gains:
    """Mixin for frozen gain dataclasses whose fields are per-joint diagonals.

    Subclasses are frozen dataclasses whose fields are tuples of length n (or floats for
    scalar gains); the p layout follows the field order.
    """

    @classmethod
    def default(cls, n: int) -> Gains:
        """The paper's preset for n joints; every gain class defines it."""
        raise NotImplementedError(f"{cls.__name__} defines no default gains")

    @property
    def n(self) -> int:
        """Number of joints the gains are for."""
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                return len(value)
        raise DimensionError(f"{type(self).__name__} has no per-joint field")

    def layout(self) -> Layout:
        """Layout of the packed gain vector p."""
        fields = []
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            rows = len(value) if isinstance(value, tuple) else 1
            fields.append(Field(f.name, rows, description=f.metadata.get("doc", "")))
        return Layout(tuple(fields))

    def pack(self) -> np.ndarray:
        """The flat gain vector p."""
        lay = self.layout()
        return lay.pack({k: getattr(self, k) for k in lay.names})

    def from_p(self, p: object) -> Gains:
        """Validated gains of this type from a flat vector p in this layout."""
        lay = self.layout()
        arr = np.asarray(p, dtype=float).ravel()
        if arr.size != lay.size:
            raise DimensionError(f"p: expected {lay.size} gains {list(lay.names)}, got {arr.size}")
        blocks = lay.unpack(arr)
        values = {
            k: tuple(blocks[k]) if isinstance(getattr(self, k), tuple) else float(blocks[k][0])
            for k in lay.names
        }
        return type(self)(**values)

    def replace(self, **changes: Any) -> Gains:
        """Return a validated copy with some gains replaced."""
        names = [f.name for f in dataclasses.fields(self)]  # type: ignore[arg-type]
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise UnknownNameError(
                f"unknown gain(s) {unknown} for {type(self).__name__}; expected one of {names}"
            )
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def units(self) -> dict[str, str]:
        """The unit of each gain by field name (its ``unit`` metadata; ``"1"``: none)."""
        return {f.name: f.metadata["unit"] for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def values(self) -> dict[str, Any]:
        """The gains by field name, as stored (tuples for diagonals)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    #: Plain-JSON view
    as_dict = record


@dataclass(frozen=True)
class Controller:
    """A controller that obeys the contract ``step(z, y, r, p) -> (tau, z_next)``.

    Attributes
    ----------
    name
        Registry name, e.g. ``"tdc"``.
    n
        Number of joints.
    h
        Sample time (s) the step was built for.
    delay_steps
        d in L = d h.
    step
        The CasADi Function with inputs ``z, y, r, p`` and outputs ``tau, z_next``.
    z_layout, y_layout, r_layout, p_layout
        Named layouts of the four inputs.
    gains
        The gains packed into the default p.
    options
        Structural choices the step was built with (measurement model, ...), for reports.
    """

    name: str
    n: int
    h: float
    delay_steps: int
    step: ca.Function
    z_layout: Layout
    y_layout: Layout
    r_layout: Layout
    p_layout: Layout
    gains: Gains
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def p(self) -> np.ndarray:
        """Default gain vector, packed from :attr:`gains`."""
        return self.gains.pack()

    def z0(self) -> np.ndarray:
        """Initial memory: all zeros (the paper's K_GE(0) = 0, no past torque)."""
        return np.zeros(self.z_layout.size)

    def describe(self) -> dict[str, Any]:
        """Plain-JSON description: layouts, options and gains."""
        return {
            "name": self.name,
            "n": self.n,
            "h": self.h,
            "delay_steps": self.delay_steps,
            "options": dict(self.options),
            "gains": self.gains.as_dict(),
            "z": list(self.z_layout.names),
            "y": list(self.y_layout.names),
            "p": list(self.p_layout.names),
        }


LawFn = Callable[
    [dict[str, ca.SX], dict[str, ca.SX], dict[str, ca.SX], dict[str, ca.SX]],
    tuple[ca.SX, dict[str, ca.SX]],
]


def make_controller(
    name: str,
    n: int,
    h: float,
    delay_steps: int,
    gains: Gains,
    z_fields: tuple[Field, ...],
    y_fields: tuple[Field, ...],
    law: LawFn,
    options: dict[str, Any] | None = None,
) -> Controller:
    """Assemble a :class:`Controller` from a symbolic law.

    ``law(z, y, r, p)`` receives dictionaries of SX blocks by field name and returns the
    torque and the next value of every z field.
    """
    unknown = [f.name for f in y_fields if f.name not in SENSOR_SIGNALS]
    if unknown:
        raise UnknownNameError(
            f"{name}: y fields {unknown} are not sensor signals {list(SENSOR_SIGNALS)}"
        )
    if gains.n != n:
        raise DimensionError(f"{name}: gains are for {gains.n} joints, the controller for {n}")
    zl, yl, rl, pl = Layout(z_fields), Layout(y_fields), reference_layout(n), gains.layout()
    syms = {k: ca.SX.sym(k, lay.size) for k, lay in (("z", zl), ("y", yl), ("r", rl), ("p", pl))}
    blocks = {
        k: {f.name: _block(syms[k], lay, f) for f in lay.fields}
        for k, lay in (("z", zl), ("y", yl), ("r", rl), ("p", pl))
    }
    tau, z_next = law(blocks["z"], blocks["y"], blocks["r"], blocks["p"])
    missing = [f for f in zl.names if f not in z_next]
    if missing:
        raise UnknownNameError(f"{name}: law did not update z fields {missing}")
    zn = ca.vertcat(*[ca.vec(z_next[f]) for f in zl.names]) if zl.size else ca.SX(0, 1)
    step = ca.Function(
        f"{name.replace('-', '_')}_step",
        [syms["z"], syms["y"], syms["r"], syms["p"]],
        [tau, zn],
        ["z", "y", "r", "p"],
        ["tau", "z_next"],
    )
    return Controller(
        name, n, float(h), int(delay_steps), step, zl, yl, rl, pl, gains, options or {}
    )


def _block(sym: ca.SX, layout: Layout, f: Field) -> ca.SX:
    piece = sym[layout.slice(f.name)]
    return ca.reshape(piece, f.rows, f.cols) if f.cols > 1 else piece
