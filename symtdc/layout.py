"""Named layouts of flat vectors (controller memory z, gains p, measurements y).

A :class:`Layout` is an ordered list of :class:`Field` objects. Each field is a block of
a flat vector with a name and a shape ``(rows, cols)`` stored column-major, so traces,
plots, C headers and error messages can speak in names rather than indices.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from symtdc.errors import DimensionError, UnknownNameError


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
        for f in self.fields:
            if f.name == name:
                return f
        raise UnknownNameError(f"no field {name!r} in layout; expected one of {list(self.names)}")

    def slice(self, name: str) -> slice:
        """Slice of the flat vector that holds field ``name``."""
        hit = self._slices.get(name)
        if hit is not None:
            return hit
        raise UnknownNameError(f"no field {name!r} in layout; expected one of {list(self.names)}")

    def entry_names(self) -> list[str]:
        """Flat names of every entry, in vector order."""
        return list(self._entry_names)

    @functools.cached_property
    def _entry_names(self) -> tuple[str, ...]:
        return tuple(n for f in self.fields for n in f.entry_names())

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
        names = self.names
        missing = [n for n in names if n not in values]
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
