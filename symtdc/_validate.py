"""Input validation helpers shared by parameter and gain dataclasses.

Every helper names the argument, shows what it received and what it expected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from symtdc.errors import DimensionError, ParameterError

Vector = tuple[float, ...]


def _as_array(name: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}: cannot read {value!r} as numbers ({exc})") from None
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: values must be finite, got {arr.tolist()}")
    return arr


def vector(
    name: str,
    value: object,
    *,
    n: int | None = None,
    sign: str = "any",
) -> Vector:
    """Validate a 1-D vector of finite numbers.

    Parameters
    ----------
    name
        Argument name used in error messages.
    value
        Scalar or sequence.
    n
        Required length, or ``None`` for any length >= 1.
    sign
        ``"positive"``, ``"nonnegative"`` or ``"any"``.
    """
    if isinstance(value, (tuple, list)) and value and all(type(x) in (float, int) for x in value):
        # plain numbers (every dataclass copy in a sweep): the same checks without numpy
        vals = tuple(float(x) for x in value)
        if not all(math.isfinite(x) for x in vals):
            raise ParameterError(f"{name}: values must be finite, got {list(vals)}")
        if n is not None and len(vals) != n:
            raise DimensionError(f"{name}: expected {n} values (one per joint), got {len(vals)}")
        _check_sign(name, vals, sign)
        return vals
    arr = _as_array(name, value)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1 or arr.size == 0:
        raise DimensionError(f"{name}: expected a vector, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise DimensionError(f"{name}: expected {n} values (one per joint), got {arr.size}")
    vals = tuple(float(v) for v in arr)
    _check_sign(name, vals, sign)
    return vals


def scalar(name: str, value: object, *, sign: str = "any") -> float:
    """Validate one finite number."""
    arr = _as_array(name, value)
    if arr.size != 1:
        raise DimensionError(f"{name}: expected one number, got shape {arr.shape}")
    _check_sign(name, (float(arr.reshape(())),), sign)
    return float(arr.reshape(()))


def diagonal(name: str, value: object, *, positive_definite: bool = True) -> Vector:
    """Validate a diagonal matrix given as its diagonal or as a square matrix.

    A square matrix with non-zero off-diagonal entries is rejected, as is a diagonal that
    is not positive when ``positive_definite`` is set.
    """
    arr = _as_array(name, value)
    if arr.ndim == 2:
        if arr.shape[0] != arr.shape[1]:
            raise DimensionError(
                f"{name}: expected a square diagonal matrix, got shape {arr.shape}"
            )
        off = arr - np.diag(np.diag(arr))
        if np.any(off != 0.0):
            raise ParameterError(
                f"{name}: must be diagonal, got off-diagonal entries {off[off != 0].tolist()}"
            )
        arr = np.diag(arr)
    sign = "positive" if positive_definite else "nonnegative"
    try:
        return vector(name, arr, sign=sign)
    except ParameterError as exc:
        if positive_definite and "must be >" in str(exc):
            raise ParameterError(
                f"{name}: must be positive definite (all diagonal entries > 0), "
                f"got diagonal {arr.tolist()}"
            ) from None
        raise


def same_length(owner: str, **vectors: Sequence[float]) -> int:
    """Check that named vectors share one length and return it."""
    lengths = {k: len(v) for k, v in vectors.items()}
    if len(set(lengths.values())) != 1:
        raise DimensionError(f"{owner}: all per-joint vectors must have one length, got {lengths}")
    return next(iter(lengths.values()))


def positive_int(name: str, value: object) -> int:
    """Validate an integer >= 1 (a float like 2.0 is accepted, 1.5 is not)."""
    if isinstance(value, bool):
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}")
    try:
        f = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}") from None
    if not math.isfinite(f) or f != int(f) or f < 1:
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}")
    return int(f)


def _check_sign(name: str, vals: tuple[float, ...], sign: str) -> None:
    shown = vals[0] if len(vals) == 1 else list(vals)
    if sign == "positive" and any(x <= 0 for x in vals):
        raise ParameterError(f"{name}: must be > 0, got {shown}")
    if sign == "nonnegative" and any(x < 0 for x in vals):
        raise ParameterError(f"{name}: must be >= 0, got {shown}")
