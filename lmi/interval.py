"""Interval evaluation of a CasADi SX Function, vectorised over many boxes.

The Function's algorithm (its instruction list) is replayed on intervals [lo, hi], each a
numpy array over a batch of boxes. Every result is rounded outward by one ulp per bound
(two for the transcendental functions), so the enclosure holds in floating point as well
as in exact arithmetic. The rules are a table by CasADi operation (:data:`RULES`), replayed
by the one walker of instruction lists, :mod:`symtdc.instructions`. An operation without
an interval rule raises :class:`IntervalUnsupportedError`; callers then report no
guaranteed bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from symtdc.errors import UnsupportedOperationError
from symtdc.instructions import program, stack

Interval = tuple[np.ndarray, np.ndarray]

_INF = np.inf


class IntervalUnsupportedError(UnsupportedOperationError):
    """The Function uses an operation without an interval rule here."""


def _out(lo: np.ndarray, hi: np.ndarray, ulps: int = 1) -> Interval:
    lo = np.where(np.isnan(lo), -_INF, lo)
    hi = np.where(np.isnan(hi), _INF, hi)
    for _ in range(ulps):
        lo = np.nextafter(lo, -_INF)
        hi = np.nextafter(hi, _INF)
    return lo, hi


def _mul(a: Interval, b: Interval) -> Interval:
    with np.errstate(invalid="ignore"):
        prods = np.stack([a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]])
    prods = np.where(np.isnan(prods), 0.0, prods)  # 0 * inf at an endpoint
    return _out(prods.min(axis=0), prods.max(axis=0))


def _inv(b: Interval) -> Interval:
    pos = (b[0] > 0) | (b[1] < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(pos, 1.0 / b[1], -_INF)
        hi = np.where(pos, 1.0 / b[0], _INF)
    return _out(lo, hi)


def _sq(a: Interval) -> Interval:
    l2, h2 = a[0] ** 2, a[1] ** 2
    zero = (a[0] <= 0) & (a[1] >= 0)
    return _out(np.where(zero, 0.0, np.minimum(l2, h2)), np.maximum(l2, h2))


def _has_point(lo: np.ndarray, hi: np.ndarray, phase: float) -> np.ndarray:
    """True where [lo, hi] contains phase + 2 π k for some integer k (conservatively)."""
    two_pi = 2 * math.pi
    with np.errstate(invalid="ignore"):
        k = np.ceil((lo - phase) / two_pi - 1e-12)
        x = phase + two_pi * k
        slack = 1e-12 * (1 + np.abs(hi))
        return ~np.isfinite(lo) | ~np.isfinite(hi) | (x <= hi + slack)


def _periodic(
    a: Interval, f: Callable[[np.ndarray], np.ndarray], top: float, bot: float
) -> Interval:
    lo, hi = a
    with np.errstate(invalid="ignore"):
        fl, fh = f(lo), f(hi)
    big = ~((hi - lo) < 2 * math.pi)
    vmax = np.where(big | _has_point(lo, hi, top), 1.0, np.maximum(fl, fh))
    vmin = np.where(big | _has_point(lo, hi, bot), -1.0, np.minimum(fl, fh))
    vmax = np.where(np.isnan(vmax), 1.0, vmax)
    vmin = np.where(np.isnan(vmin), -1.0, vmin)
    lo2, hi2 = _out(vmin, vmax, 2)
    return np.maximum(lo2, -1.0), np.minimum(hi2, 1.0)


def _monotone(f: Callable[[np.ndarray], np.ndarray]) -> Callable[[Interval], Interval]:
    def g(a: Interval) -> Interval:
        with np.errstate(all="ignore"):
            return _out(f(a[0]), f(a[1]), 2)

    return g


def _fabs(a: Interval) -> Interval:
    lo, hi = a
    neg, pos = hi <= 0, lo >= 0
    return (
        np.where(pos, lo, np.where(neg, -hi, 0.0)),
        np.where(pos, hi, np.where(neg, -lo, np.maximum(-lo, hi))),
    )


def _pow(a: Interval, b: Interval) -> Interval:
    if np.all(b[0] == b[1]):  # a constant exponent
        e = float(b[0].flat[0]) if b[0].size else 1.0
        if np.all(b[0] == e):
            if e == int(e):
                k = int(e)
                if k == 0:
                    return np.ones_like(a[0]), np.ones_like(a[0])
                base = a if k > 0 else _inv(a)
                k = abs(k)
                if k % 2 == 1:
                    return _out(base[0] ** k, base[1] ** k)
                m = _fabs(base)
                return _out(m[0] ** k, m[1] ** k)
            lo = np.clip(a[0], 0.0, None)
            hi = np.clip(a[1], 0.0, None)
            with np.errstate(divide="ignore"):
                if e > 0:
                    return _out(lo**e, hi**e, 2)
                return _out(hi**e, lo**e, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        la = _monotone(np.log)((np.clip(a[0], 0.0, None), np.clip(a[1], 0.0, None)))
    return _monotone(np.exp)(_mul(b, la))


def _if_else_zero(c: Interval, x: Interval) -> Interval:
    true = (c[0] > 0) | (c[1] < 0)
    false = (c[0] == 0) & (c[1] == 0)
    lo = np.where(true, x[0], np.where(false, 0.0, np.minimum(x[0], 0.0)))
    hi = np.where(true, x[1], np.where(false, 0.0, np.maximum(x[1], 0.0)))
    return lo, hi


def _compare(strict: bool) -> Callable[[Interval, Interval], Interval]:
    def g(a: Interval, b: Interval) -> Interval:
        yes = a[1] < b[0] if strict else a[1] <= b[0]
        no = a[0] >= b[1] if strict else a[0] > b[1]
        return np.where(yes, 1.0, 0.0), np.where(no, 0.0, 1.0)

    return g


#: interval rules by CasADi operation
RULES: dict[int, Callable[..., Interval]] = {
    ca.OP_NEG: lambda a: (-a[1], -a[0]),
    ca.OP_TWICE: lambda a: _out(2 * a[0], 2 * a[1]),
    ca.OP_SQ: _sq,
    ca.OP_INV: _inv,
    ca.OP_SQRT: lambda a: _out(np.sqrt(np.clip(a[0], 0, None)), np.sqrt(np.clip(a[1], 0, None))),
    ca.OP_SIN: lambda a: _periodic(a, np.sin, math.pi / 2, -math.pi / 2),
    ca.OP_COS: lambda a: _periodic(a, np.cos, 0.0, math.pi),
    ca.OP_EXP: _monotone(np.exp),
    ca.OP_LOG: _monotone(lambda x: np.log(np.clip(x, 0, None))),
    ca.OP_TANH: _monotone(np.tanh),
    ca.OP_ATAN: _monotone(np.arctan),
    ca.OP_SINH: _monotone(np.sinh),
    ca.OP_ASINH: _monotone(np.arcsinh),
    ca.OP_ERF: _monotone(lambda x: np.vectorize(math.erf)(x) if x.size else x),
    ca.OP_FABS: _fabs,
    ca.OP_SIGN: lambda a: (np.sign(a[0]), np.sign(a[1])),
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_ADD: lambda a, b: _out(a[0] + b[0], a[1] + b[1]),
    ca.OP_SUB: lambda a, b: _out(a[0] - b[1], a[1] - b[0]),
    ca.OP_MUL: _mul,
    ca.OP_DIV: lambda a, b: _mul(a, _inv(b)),
    ca.OP_POW: _pow,
    ca.OP_CONSTPOW: _pow,
    ca.OP_FMIN: lambda a, b: (np.minimum(a[0], b[0]), np.minimum(a[1], b[1])),
    ca.OP_FMAX: lambda a, b: (np.maximum(a[0], b[0]), np.maximum(a[1], b[1])),
    ca.OP_IF_ELSE_ZERO: _if_else_zero,
    ca.OP_LT: _compare(True),
    ca.OP_LE: _compare(False),
}


class IntervalFunction:
    """Interval version of an SX Function.

    Parameters
    ----------
    f
        A CasADi SX Function (``f.is_a("SXFunction")``).

    Raises
    ------
    IntervalUnsupportedError
        If ``f`` is not an SX Function or uses an operation without an interval rule.
    """

    def __init__(self, f: ca.Function) -> None:
        if not f.is_a("SXFunction"):
            raise IntervalUnsupportedError(f"{f.name()}: interval evaluation needs an SX Function")
        self.f = f
        self.program = program(f)
        self.program.require(RULES, "interval", IntervalUnsupportedError)

    def __call__(self, inputs: Sequence[Interval]) -> list[Interval]:
        """Enclosures of every output nonzero.

        Parameters
        ----------
        inputs
            Per input, (lo, hi) arrays of shape (nnz of the input, batch).

        Returns
        -------
        list of (lo, hi)
            Per output, arrays of shape (nnz of the output, batch).
        """
        batch = inputs[0][0].shape[1]

        def constant(c: float) -> Interval:
            value = np.full(batch, c)
            return value, value

        boxes = [list(zip(lo, hi, strict=True)) for lo, hi in inputs]
        outs = self.program.run(RULES, boxes, constant)
        return [(stack([v[0] for v in o], batch), stack([v[1] for v in o], batch)) for o in outs]
