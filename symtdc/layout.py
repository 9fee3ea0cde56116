"""Named layouts of flat vectors, and the closed loop's, with the sensor table.

A :class:`Layout` is an ordered list of :class:`Field` objects. Each field is a block of
a flat vector with a name and a shape ``(rows, cols)`` stored column-major, so traces,
plots, C headers and error messages can speak in names rather than indices (controller
memory z, gains p, measurements y).

The closed loop's vectors are declared here once. At sample k the closed-loop step maps
the state s_k and the inputs u_k to s_{k+1} and one trace column
(:mod:`symtdc.simulation.loop`):

* :func:`state_layout`: s = (q, dq, a_prev, z): the plant state x = (q, dq), the
  acceleration reading a_prev for the next sample, and the controller memory z;
* :func:`input_layout`: u_k = (t_k, noise, q_d, q̇_d, q̈_d, quantum);
* :func:`trace_layout`: what is kept of each sample;
* :data:`SENSORS`: each signal a controller may put in y, the field of s it reads and
  what it means.

The simulator, the sweep runner, the benchmarks and the C generator's replay and
processor-in-the-loop programs all read these, so a new sensor or state field is one
row here.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from symtdc.errors import DimensionError, UnknownNameError

if TYPE_CHECKING:
    from symtdc.controllers.base import Controller


@dataclass(frozen=True)
class Field:
    """One named block of a flat vector.

    Parameters
    ----------
    name
        Symbol-like name, e.g. ``"tau_hist"`` or ``"KP"``.
    rows, cols
        Shape of the block; entries are stored column by column.
    description
        One line for docs, headers and ``--help``.
    """

    name: str
    rows: int
    cols: int = 1
    description: str = ""

    @property
    def size(self) -> int:
        """Number of scalar entries."""
        return self.rows * self.cols

    def entry_names(self) -> list[str]:
        """Flat, 1-based names of the entries: ``KP_1`` or ``tau_hist_2_1``."""
        if self.cols == 1:
            return [f"{self.name}_{i + 1}" for i in range(self.rows)]
        return [f"{self.name}_{i + 1}_{k + 1}" for k in range(self.cols) for i in range(self.rows)]


@dataclass(frozen=True)
class Layout:
    """An ordered set of fields packed into one flat vector."""

    fields: tuple[Field, ...]

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate field names in layout: {names}")

    @functools.cached_property
    def size(self) -> int:
        """Total length of the flat vector."""
        return sum(f.size for f in self.fields)

    @functools.cached_property
    def _slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for f in self.fields:
            out[f.name] = slice(start, start + f.size)
            start += f.size
        return out

    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        """Field names in order."""
        return tuple(f.name for f in self.fields)

    def field(self, name: str) -> Field:
        """Return the field called ``name``."""
        self.slice(name)  # an unknown name refused
        return self.fields[self.names.index(name)]

    def slice(self, name: str) -> slice:
        """Slice of the flat vector that holds field ``name``."""
        hit = self._slices.get(name)
        if hit is not None:
            return hit
        raise UnknownNameError(f"no field {name!r} in layout; expected one of {list(self.names)}")

    def entry_names(self) -> list[str]:
        """Flat names of every entry, in vector order."""
        return [n for f in self.fields for n in f.entry_names()]

    def unpack(self, vec: np.ndarray) -> dict[str, np.ndarray]:
        """Split a flat vector (or a ``(size, N)`` trajectory) into named blocks.

        A vector gives arrays of shape ``(rows,)`` or ``(rows, cols)``; a trajectory
        gives ``(N, size_of_field)`` arrays, one row per sample.
        """
        arr = np.asarray(vec, dtype=float)
        if arr.shape[0] != self.size:
            raise DimensionError(
                f"vector has {arr.shape[0]} entries, layout {list(self.names)} expects {self.size}"
            )
        out: dict[str, np.ndarray] = {}
        for f in self.fields:
            block = arr[self.slice(f.name)]
            if arr.ndim == 1:
                out[f.name] = block.reshape((f.rows, f.cols), order="F") if f.cols > 1 else block
            else:
                out[f.name] = block.T
        return out

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """Build the flat vector from named blocks; every field must be given."""
        missing = [n for n in self.names if n not in values]
        extra = [n for n in values if n not in self._slices]
        if missing or extra:
            raise UnknownNameError(
                f"pack: missing fields {missing}, unknown fields {extra}; "
                f"expected exactly {list(self.names)}"
            )
        parts = []
        for f in self.fields:
            block = np.asarray(values[f.name], dtype=float)
            if block.size != f.size:
                raise DimensionError(
                    f"field {f.name!r} got {block.size} entries (shape {block.shape}), "
                    f"expected {f.size} (shape ({f.rows}, {f.cols}))"
                )
            parts.append(block.reshape(-1, order="F"))
        return np.concatenate(parts) if parts else np.zeros(0)


@dataclass(frozen=True)
class Sensor:
    """One signal a controller can ask for in its y layout.

    Parameters
    ----------
    name
        The y field name.
    state
        The field of the closed-loop state (:func:`state_layout`) it reads. ``q`` is
        read through the noise and encoder model of the sampled position.
    description
        What it is, as the simulator defines it (also in generated C headers).
    """

    name: str
    state: str
    description: str


#: The sensor table: y field name -> where it reads from and what it means.
SENSORS: dict[str, Sensor] = {
    s.name: s
    for s in (
        Sensor(
            "q",
            "q",
            "sampled joint positions q_k (rad), after optional noise and quantization",
        ),
        Sensor("dq", "dq", "true joint velocities at t_k (rad/s); 'ideal' measurement only"),
        Sensor(
            "ddq_prev",
            "a_prev",
            "true plant acceleration at the end of the previous sample interval, under the "
            "torque applied over it (rad/s^2); 'ideal' measurement only",
        ),
    )
}

#: Sensor name -> its meaning (the vocabulary of the controller contract).
SENSOR_SIGNALS: dict[str, str] = {name: s.description for name, s in SENSORS.items()}


@functools.cache
def plant_layout(n: int) -> Layout:
    """Layout of the plant state x = (q, dq), the first fields of s."""
    return Layout(
        (
            Field("q", n, description="plant position at t_k (rad)"),
            Field("dq", n, description="plant velocity at t_k (rad/s)"),
        )
    )


@functools.cache
def state_layout(n: int, nz: int) -> Layout:
    """Layout of the closed-loop state s = (q, dq, a_prev, z) for n joints and |z| = nz."""
    return Layout(
        (
            *plant_layout(n).fields,
            Field(
                "a_prev",
                n,
                description="plant acceleration at the end of the last interval (rad/s^2)",
            ),
            Field("z", nz, description="controller memory"),
        )
    )


def plant_state(state: Layout, s: Any) -> Any:
    """x = (q, dq) of a closed-loop state s of layout ``state`` (:func:`state_layout`), or
    of each column of a (size, B) array of states."""
    return np.concatenate([s[state.slice("q")], s[state.slice("dq")]])


@functools.cache
def input_layout(n: int) -> Layout:
    """Layout of the per-sample input column u_k of the closed-loop step."""
    return Layout(
        (
            Field("t", 1, description="sample time t_k (s)"),
            Field("noise", n, description="noise added to the sampled q (rad)"),
            Field("qd", n, description="desired position at t_k (rad)"),
            Field("dqd", n, description="desired velocity at t_k (rad/s)"),
            Field("ddqd", n, description="desired acceleration at t_k (rad/s^2)"),
            Field("quantum", 1, description="encoder step 2 pi / counts (rad), 0 for none"),
        )
    )


def trace_layout(controller: Controller) -> Layout:
    """Layout of the per-sample output column of the closed-loop step."""
    n = controller.n
    return Layout(
        (
            *plant_layout(n).fields,
            Field("tau", n, description="torque applied over [t_k, t_k+h) (N m)"),
            Field("qd", n, description="desired position (rad)"),
            Field("q_meas", n, description="position as the controller saw it (rad)"),
            Field("z", controller.z_layout.size, description="controller memory entering step k"),
        )
    )


def read_sensors(y_layout: Layout, state: Mapping[str, Any]) -> list[Any]:
    """The blocks of y in order, each read from ``state`` (state field name -> value).

    ``state`` holds the fields of :func:`state_layout` the sensors read, with ``q`` the
    position as measured; values may be numpy arrays or CasADi expressions.

    Raises
    ------
    UnknownNameError
        For a y field that is not in :data:`SENSORS`.
    """
    blocks = []
    for f in y_layout.fields:
        if f.name not in SENSORS:
            raise UnknownNameError(f"y field {f.name!r} is not a sensor; known: {list(SENSORS)}")
        blocks.append(state[SENSORS[f.name].state])
    return blocks
