"""What every controller is made of: the contract and the measurement front end.

The contract, shared by the simulator, the LMI tools and the C generator. A controller
is a discrete-time system sampled at h::

    step(z, y, r, p) -> (tau, z_next)

* ``z``: all of its memory (delayed torques, past positions, observer states, ...);
* ``y``: what it measures, drawn from the sensor vocabulary :data:`SENSOR_SIGNALS`;
* ``r``: the reference (q_d, dq_d, ddq_d);
* ``p``: the gains as a flat vector packed from a frozen :class:`Gains` dataclass.

Each of z, y, r and p has a named :class:`~symtdc.layout.Layout`.

The time delay estimation front end (:class:`TDEFrontEnd`), through which every
controller reads its sensors, owns the z fields that hold delayed torques and past
measurements, and turns the sampled measurements into the signals a law needs at
sample k (t = t_k, L = d h):

``ideal``
    q and dq are the true sampled values; ddq_{t-L} is the plant's acceleration at the
    end of interval [t_{k-d}, t_{k-d+1}) under tau_{k-d}, the torque applied over it
    (docs/choices.md, "The acceleration paired with τ_{t−L}"), so tau_{t-L} and
    ddq_{t-L} are a consistent pair.
``difference``
    dq_k = (q_k - q_{k-1}) / h and ddq_{t-L} = (q_{k-d+1} - 2 q_{k-d} + q_{k-d-1}) / h^2,
    the central second difference at t - L = t_{k-d}.

Memory starts at zero. With ``warm_start`` (the default) the first step fills the
measurement history from its own measurement (a ``primed`` flag in z records that it
has), so a start away from q = 0 does not see a jump of q_0 / h, and the first d pairs
(tau = 0, acceleration reading) are consistent. The torque history stays zero.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import casadi as ca
import numpy as np

from symtdc import _validate as v
from symtdc._outputs import plain
from symtdc.errors import DimensionError, UnknownNameError
from symtdc.layout import SENSOR_SIGNALS, Field, Layout

Measurement = Literal["ideal", "difference"]
MEASUREMENTS: tuple[str, ...] = get_args(Measurement)
Vector = tuple[float, ...]
#: named SX blocks of z, y, r or p
Blocks = dict[str, ca.SX]


def reference_layout(n: int) -> Layout:
    """Layout of r: desired position, velocity and acceleration."""
    return Layout(
        (
            Field("qd", n, description="desired position (rad)"),
            Field("dqd", n, description="desired velocity (rad/s)"),
            Field("ddqd", n, description="desired acceleration (rad/s^2)"),
        )
    )


def gain(doc: str, unit: str, check: str | None = "diagonal > 0", **options: Any) -> Any:
    """A field of a :class:`Gains` dataclass with its description, unit and check.

    ``check``: ``"diagonal > 0"`` or ``"diagonal >= 0"`` for a per-joint diagonal (its
    entries, or a diagonal square matrix), ``"> 0"`` or ``">= 0"`` for a scalar, ``None``
    for a gain its class checks itself. ``options`` go to :func:`dataclasses.field`.
    """
    return field(metadata={"doc": doc, "unit": unit, "check": check}, **options)


def per_joint(values: dict[str, Any], n: int) -> dict[str, Any]:
    """Joint 1's entries repeated on n joints (our default for n != 2)."""
    return {k: (x[0],) * n if isinstance(x, tuple) else x for k, x in values.items()}


class Gains:
    """Mixin for frozen gain dataclasses whose fields are per-joint diagonals.

    Subclasses are frozen dataclasses whose fields are tuples of length n (or floats for
    scalar gains), declared with :func:`gain`; the p layout follows the field order.
    """

    def __post_init__(self) -> None:
        """Validate each field by its ``check`` (:func:`gain`); the diagonals share n."""
        diagonals: dict[str, Vector] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            check, value = f.metadata.get("check"), getattr(self, f.name)
            if check in ("> 0", ">= 0"):
                sign = "positive" if check == "> 0" else "nonnegative"
                value = v.scalar(f.name, value, sign=sign)
            elif check is not None:
                value = v.diagonal(f.name, value, positive_definite=check == "diagonal > 0")
                diagonals[f.name] = value
            object.__setattr__(self, f.name, value)
        if diagonals:
            v.same_length(type(self).__name__, **diagonals)

    @classmethod
    def paper(cls) -> Gains:
        """The paper's gains (section 5), for n = 2."""
        raise NotImplementedError(f"{cls.__name__} defines no default gains")

    @classmethod
    def default(cls, n: int) -> Gains:
        """The preset: :meth:`paper` for n = 2; joint 1's values on every joint otherwise."""
        return cls.paper() if n == 2 else cls(**per_joint(cls.paper().values(), n))

    @property
    def n(self) -> int:
        """Number of joints the gains are for."""
        for value in self.values().values():
            if isinstance(value, tuple):
                return len(value)
        raise DimensionError(f"{type(self).__name__} has no per-joint field")

    def _fields(self) -> list[tuple[dataclasses.Field[Any], Any]]:
        """Each gain's dataclass field and value, in the order of p."""
        return [(f, getattr(self, f.name)) for f in dataclasses.fields(self)]  # type: ignore[arg-type]

    def layout(self) -> Layout:
        """Layout of the packed gain vector p."""
        return Layout(
            tuple(
                Field(f.name, len(x) if isinstance(x, tuple) else 1, description=f.metadata["doc"])
                for f, x in self._fields()
            )
        )

    def pack(self) -> np.ndarray:
        """The flat gain vector p."""
        return self.layout().pack(self.values())

    def from_p(self, p: object) -> Gains:
        """Validated gains of this type from a flat vector p in this layout."""
        lay = self.layout()
        arr = np.asarray(p, dtype=float).ravel()
        if arr.size != lay.size:
            raise DimensionError(f"p: expected {lay.size} gains {list(lay.names)}, got {arr.size}")
        blocks, now = lay.unpack(arr), self.values()
        return self.replace(
            **{k: tuple(x) if isinstance(now[k], tuple) else float(x[0]) for k, x in blocks.items()}
        )

    def replace(self, **changes: Any) -> Gains:
        """Return a validated copy with some gains replaced."""
        names = list(self.values())
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise UnknownNameError(
                f"unknown gain(s) {unknown} for {type(self).__name__}; expected one of {names}"
            )
        return self._replaced(changes)

    def _replaced(self, changes: dict[str, Any]) -> Gains:
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def units(self) -> dict[str, str]:
        """The unit of each gain by field name (its ``unit`` metadata; ``"1"``: none)."""
        return {f.name: f.metadata["unit"] for f, _ in self._fields()}

    def values(self) -> dict[str, Any]:
        """The gains by field name, as stored (tuples for diagonals)."""
        return {f.name: x for f, x in self._fields()}

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view: the gains by field name."""
        return {k: plain(x) for k, x in self.values().items()}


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


@dataclass(frozen=True)
class TDESignals:
    """Symbolic signals at sample k: q, dq, ddq_{t-L} and tau_{t-L}."""

    q: ca.SX
    dq: ca.SX | None
    ddq_L: ca.SX | None
    tau_L: ca.SX


@dataclass(frozen=True)
class TDEFrontEnd:
    """Delay buffers and measurement model of a controller; the measured signal source.

    Its values come from :class:`~symtdc.controllers.family.BuildOptions`, which
    validates them.

    Parameters
    ----------
    n
        Number of joints.
    h
        Sample time (s), > 0.
    delay_steps
        d >= 1 with L = d h.
    measurement
        ``"ideal"`` or ``"difference"`` (module docstring).
    warm_start
        Fill the measurement history from the first measurement (module docstring).
    velocity, acceleration
        Whether the measured velocity and the delayed acceleration reading are needed.
        A controller that takes them from the observer drops one or both, and with them
        their sensor signals and history (``TDESignals.dq`` / ``ddq_L`` are then None).
    """

    n: int
    h: float
    delay_steps: int = 1
    measurement: Measurement = "ideal"
    warm_start: bool = True
    velocity: bool = True
    acceleration: bool = True

    def z_fields(self) -> tuple[Field, ...]:
        """Memory: d past torques, and past accelerations or positions."""
        n, d = self.n, self.delay_steps
        fields = [Field("tau_hist", n, d, "past torques tau_{k-1} ... tau_{k-d} (N m)")]
        if self._kept is not None:
            name, depth, _ = self._kept
            what = f"past positions q_{{k-1}} ... q_{{k-{depth}}} (rad)"
            if name == "ddq_hist":
                what = "past acceleration readings, newest first (rad/s^2)"
            fields.append(Field(name, n, depth, what))
        if self._primes:
            fields.append(Field("primed", 1, description="1 once the history holds measurements"))
        return tuple(fields)

    @property
    def _q_depth(self) -> int:
        """Past positions the difference measurement needs: d + 1 for q̈_{t-L}, 1 for q̇."""
        if self.acceleration:
            return self.delay_steps + 1
        return 1 if self.velocity else 0

    @property
    def _kept(self) -> tuple[str, int, str] | None:
        """The measurement history in z: its field, its depth and the y field it keeps."""
        if self.measurement == "ideal" and self.delay_steps > 1 and self.acceleration:
            return "ddq_hist", self.delay_steps - 1, "ddq_prev"
        if self.measurement == "difference" and self._q_depth:
            return "q_hist", self._q_depth, "q"
        return None

    @property
    def _primes(self) -> bool:
        return self.warm_start and self._kept is not None

    def _history(self, z: Blocks, y: Blocks) -> Blocks:
        """Measurement history as used at this step (filled from y on the first step)."""
        if self._kept is None:
            return {}
        name, depth, source = self._kept
        if not self._primes:
            return {name: z[name]}
        return {name: ca.if_else(z["primed"] > 0.5, z[name], ca.repmat(y[source], 1, depth))}

    def y_fields(self) -> tuple[Field, ...]:
        """Measurements: q always; dq and ddq_prev for ``ideal`` (when needed)."""
        fields = [Field("q", self.n, description="measured position (rad)")]
        if self.measurement == "ideal" and self.velocity:
            fields.append(Field("dq", self.n, description="measured velocity (rad/s)"))
        if self.measurement == "ideal" and self.acceleration:
            fields.append(
                Field(
                    "ddq_prev", self.n, description="acceleration at the end of the last interval"
                )
            )
        return tuple(fields)

    def signals(self, z: Blocks, y: Blocks, p: Blocks | None = None) -> TDESignals:
        """Signals at sample k from memory z and measurements y (``p``, the gains, unused)."""
        d, h = self.delay_steps, self.h
        tau_hist = _cols(z["tau_hist"], d)
        hist = self._history(z, y)
        if self.measurement == "ideal":
            ddq_ideal = None
            if self.acceleration:
                readings = [y["ddq_prev"], *_cols(hist.get("ddq_hist"), d - 1)]
                ddq_ideal = readings[d - 1]
            dq_ideal = y["dq"] if self.velocity else None
            return TDESignals(y["q"], dq_ideal, ddq_ideal, tau_hist[d - 1])
        qs = [y["q"], *_cols(hist.get("q_hist"), self._q_depth)]
        dq = (qs[0] - qs[1]) / h if self.velocity else None
        ddq_L = (qs[d - 1] - 2 * qs[d] + qs[d + 1]) / h**2 if self.acceleration else None
        return TDESignals(y["q"], dq, ddq_L, tau_hist[d - 1])

    def update(self, z: Blocks, y: Blocks, tau: ca.SX, p: Blocks | None = None) -> Blocks:
        """Next value of each front-end z field after applying ``tau`` at sample k."""
        d = self.delay_steps
        out = {"tau_hist": ca.horzcat(tau, *_cols(z["tau_hist"], d)[: d - 1])}
        if self._kept is not None:
            name, depth, source = self._kept
            hist = self._history(z, y)[name]
            out[name] = ca.horzcat(y[source], *_cols(hist, depth)[: depth - 1])
        if self._primes:
            out["primed"] = ca.SX(1)
        return out

    def describe(self) -> dict[str, object]:
        """Structural choices, for reports."""
        return {
            "measurement": self.measurement,
            "delay_steps": self.delay_steps,
            "h": self.h,
            "warm_start": self.warm_start,
            "velocity": "measured",
        }


def _cols(block: ca.SX | None, count: int) -> list[ca.SX]:
    if block is None or count == 0:
        return []
    return [block[:, k] for k in range(count)]
