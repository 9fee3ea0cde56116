"""How far a float evaluation of an SX Function can be from the double one: a bound.

This is a running (first-order) rounding error analysis in the sense of Wilkinson, run
over the Function's own instruction list, which is the statement list of the generated
C. For every instruction it carries the double value v and a bound e on |v_float - v|:

* an input or constant starts with its rounding to float, |x - fl32(x)|;
* an operation propagates the bounds of its operands through its derivatives
  (|d(xy)| <= |y| e_x + |x| e_y + e_x e_y, ...), then adds its own rounding
  u (|v| + propagated), u = 2^-24, plus 2^-150 for underflow;
* a math function adds the error bound of its implementation
  (:data:`codegen.portable.PORTABLE_BOUNDS` or the libm assumption);
* a discontinuous operation (comparison, sign, floor, if_else, a division by a value
  within its error of zero) flags the evaluation as *uncertain* when its operand lies
  within its error bound of the discontinuity: there the float program may take the
  other branch and no small bound exists.

The float C is then expected within ``2 e`` of the double Function (the factor covers
second-order terms). This gives a tolerance that is computed per input and per output,
from the algorithm, instead of a number picked by hand. The rules are tables by CasADi
operation (the double value :data:`_PY`, the bound :data:`_BOUNDS`), replayed by the one
walker of instruction lists, :mod:`symtdc.instructions`.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from symtdc.codegen.errors import CodegenError
from symtdc.codegen.kernel import as_sx
from symtdc.codegen.options import Math
from symtdc.codegen.portable import LIBM_BOUND, PORTABLE_BOUNDS, ErrorBound
from symtdc.instructions import program

U = 2.0**-24  # unit roundoff of float (round to nearest)
EPS = 2.0**-23  # float machine epsilon, ulp(1)
TINY = 2.0**-150  # half the smallest subnormal spacing
FLOAT_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class FloatBound:
    """Double values of the outputs, their float emulation, and error bounds.

    Attributes
    ----------
    values
        Output values evaluated in double, one array per output.
    emulated
        The float program's values where they are known exactly (see ``exact``);
        elsewhere the float rounding of a double evaluation, for information.
    bounds
        Bounds on |float - double|, same shapes.
    exact
        True where every operation leading to the entry is an IEEE-754 basic
        operation (+ - * / sqrt, comparisons, fmin, fabs, ...): the float program then
        computes exactly ``emulated``, since each of those is one correct rounding,
        which a double evaluation rounded to float reproduces (53 >= 2 * 24 + 2 bits).
    uncertain
        Why the float program may take another branch than the double one, or ``None``.
    """

    values: list[np.ndarray]
    emulated: list[np.ndarray]
    bounds: list[np.ndarray]
    exact: list[np.ndarray]
    uncertain: str | None

    def check(self, outputs: Sequence[np.ndarray], factor: float = 2.0) -> list[str]:
        """Entries of ``outputs`` (float results) that break the analysis.

        An exact entry must equal its emulation bit for bit; any other must be within
        ``factor`` times its bound of the double value.
        """
        bad = []
        for i, (got, v, f, b, ex) in enumerate(
            zip(outputs, self.values, self.emulated, self.bounds, self.exact, strict=True)
        ):
            got = np.asarray(got, dtype=float).ravel()
            for j in range(got.size):
                if ex[j]:
                    if not _same(got[j], f[j]):
                        bad.append(
                            f"output {i}[{j}]: float {got[j]!r} is not the IEEE result "
                            f"{f[j]!r} (double {v[j]!r})"
                        )
                elif not abs(got[j] - v[j]) <= factor * b[j] + TINY:
                    bad.append(
                        f"output {i}[{j}]: float {got[j]!r}, double {v[j]!r}, |diff| "
                        f"{abs(got[j] - v[j]):.3e} > {factor:g} x bound {b[j]:.3e}"
                    )
        return bad


def _f32(x: float) -> float:
    with np.errstate(over="ignore"):
        return float(np.float32(x))


class _UncertainError(Exception):
    pass


class _Float(NamedTuple):
    """A work entry: double value v, the float program's f, the bound e on |f - v|,
    whether f is known exactly, and why this instruction may take another branch."""

    v: float
    f: float
    e: float
    exact: bool
    why: str | None = None


#: an operation's error bound from (x, e_x, y, e_y, z); a math function's bound by name
_Bound = Callable[[float, float, float, float, float], float]
_MathBound = Callable[..., float]


def _entry(x: float) -> _Float:
    """An input or constant: rounded to float."""
    f = _f32(x)
    return _Float(x, f, abs(x - f), True)


#: operations that are one correct rounding (or exact) in IEEE 754
IEEE_OPS: frozenset[int] = frozenset((
    ca.OP_ASSIGN, ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_NEG, ca.OP_FABS, ca.OP_SQ,
    ca.OP_TWICE, ca.OP_INV, ca.OP_SQRT, ca.OP_FMIN, ca.OP_FMAX, ca.OP_SIGN, ca.OP_COPYSIGN,
    ca.OP_FLOOR, ca.OP_CEIL, ca.OP_FMOD, ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT,
    ca.OP_AND, ca.OP_OR, ca.OP_IF_ELSE_ZERO,
))  # fmt: skip
#: operations with a discrete result: a different float result is another branch
DISCRETE_OPS: frozenset[int] = frozenset((
    ca.OP_SIGN, ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT, ca.OP_AND, ca.OP_OR,
    ca.OP_FLOOR, ca.OP_CEIL,
))  # fmt: skip


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def float_error_bound(
    fn: ca.Function, inputs: Sequence[np.ndarray], math_lib: Math = "portable"
) -> FloatBound:
    """Bound the float error of ``fn`` at ``inputs`` (module docstring).

    Parameters
    ----------
    fn
        The Function whose C is evaluated in float (the kernel as generated).
    inputs
        Double values of its inputs, one array per input; the float program gets
        them rounded to float.
    math_lib
        Whether the C uses portable math or the platform's libm.

    Raises
    ------
    CodegenError
        For an operation the analysis has no rule for.
    """
    fn = as_sx(fn)
    code = program(fn)
    code.require(_PY, "rounding", CodegenError)
    reasons: list[str] = []

    def trace(k: int, entry: _Float) -> None:
        if entry.why is not None:
            reasons.append(f"instruction {k}: {entry.why}")

    ins = [[_entry(float(x)) for x in np.asarray(a, dtype=float).ravel()] for a in inputs]
    outs = code.run(_RULES[math_lib], ins, _entry, trace)
    table = []  # per output: (numel, 4) of v, f, e, exact, the nonzeros first
    for i, entries in enumerate(outs):
        t = np.zeros((fn.numel_out(i), 4))
        t[: len(entries)] = [entry[:4] for entry in entries]
        table.append(t)
    return FloatBound(
        [t[:, 0] for t in table],
        [t[:, 1] for t in table],
        [t[:, 2] for t in table],
        [t[:, 3] == 1.0 for t in table],
        reasons[0] if reasons else None,
    )


def _rule(op: int, bound: _Bound) -> Callable[..., _Float]:
    """The rounding rule of one operation, with its error bound ``bound``."""

    def apply(*args: _Float) -> _Float:
        a, b = args[0], args[-1]  # b is a for a unary operation
        if len(args) == 1:
            z, fz = _value(op, a.v), _f32(_value(op, a.f))
        else:
            z, fz = _value(op, a.v, b.v), _f32(_value(op, a.f, b.f))
        used_exact = a.exact and (b.exact or (op == ca.OP_IF_ELSE_ZERO and not a.f))
        why = None
        try:
            if op in IEEE_OPS and used_exact:
                if op in DISCRETE_OPS and not _same(z, fz):
                    raise _UncertainError(f"the float operands take the other branch ({z} vs {fz})")
                if op == ca.OP_IF_ELSE_ZERO and bool(a.v) != bool(a.f):
                    raise _UncertainError("the float if_else condition differs from the double one")
                ez, is_exact = 0.0 if _same(z, fz) else abs(fz - z), True
            else:
                ez, is_exact = bound(a.v, a.e, b.v, b.e, z), False
        except _UncertainError as exc:
            why, ez, is_exact = str(exc), math.inf, False
        if math.isfinite(z) and not (abs(z) + ez <= FLOAT_MAX and math.isfinite(fz)):
            why = why or f"|value| {abs(z):.3g} may overflow float"
        return _Float(z, fz, ez, is_exact, why)

    return apply


def _value(op: int, *xs: float) -> float:
    """The double value of one operation (:data:`_PY`), with IEEE results where Python
    raises: x / 0 is a signed infinity, a domain error NaN, an overflow infinity."""
    try:
        return float(_PY[op](*xs))
    except ZeroDivisionError:
        x, y = xs[0], xs[-1]
        return math.copysign(math.inf, x) * math.copysign(1.0, y) if x else math.nan
    except (ValueError, OverflowError):
        return math.nan if op not in (ca.OP_EXP, ca.OP_SINH, ca.OP_COSH, ca.OP_POW) else math.inf


def _fmin(x: float, y: float) -> float:
    return y if math.isnan(x) else (x if math.isnan(y) else min(x, y))


def _fmax(x: float, y: float) -> float:
    return y if math.isnan(x) else (x if math.isnan(y) else max(x, y))


#: the double value of each operation, with CasADi's conventions (sign(0) = 0,
#: comparisons give 1.0 or 0.0, fmin and fmax ignore a NaN, if_else_zero(c, x) = x if c else 0)
_PY: dict[int, Callable[..., float]] = {
    ca.OP_ASSIGN: lambda x: x, ca.OP_ADD: operator.add, ca.OP_SUB: operator.sub,
    ca.OP_MUL: operator.mul, ca.OP_DIV: operator.truediv, ca.OP_NEG: operator.neg,
    ca.OP_FABS: abs, ca.OP_SQ: lambda x: x * x, ca.OP_TWICE: lambda x: 2 * x,
    ca.OP_INV: lambda x: 1 / x, ca.OP_SQRT: math.sqrt, ca.OP_EXP: math.exp,
    ca.OP_LOG: lambda x: math.log(x) if x > 0 else (-math.inf if x == 0 else math.nan),
    ca.OP_POW: math.pow, ca.OP_CONSTPOW: math.pow, ca.OP_SIN: math.sin, ca.OP_COS: math.cos,
    ca.OP_TAN: math.tan, ca.OP_ASIN: math.asin, ca.OP_ACOS: math.acos, ca.OP_ATAN: math.atan,
    ca.OP_ATAN2: math.atan2, ca.OP_SINH: math.sinh, ca.OP_COSH: math.cosh,
    ca.OP_TANH: math.tanh, ca.OP_ASINH: math.asinh, ca.OP_ERF: math.erf,
    ca.OP_EXPM1: math.expm1, ca.OP_LOG1P: math.log1p, ca.OP_HYPOT: math.hypot,
    ca.OP_FMIN: _fmin, ca.OP_FMAX: _fmax,
    ca.OP_SIGN: lambda x: (x > 0) - (x < 0) if not math.isnan(x) else x,
    ca.OP_COPYSIGN: math.copysign, ca.OP_FLOOR: math.floor, ca.OP_CEIL: math.ceil,
    ca.OP_FMOD: math.fmod, ca.OP_LT: operator.lt, ca.OP_LE: operator.le, ca.OP_EQ: operator.eq,
    ca.OP_NE: operator.ne, ca.OP_NOT: operator.not_,
    ca.OP_AND: lambda x, y: bool(x) and bool(y), ca.OP_OR: lambda x, y: bool(x) or bool(y),
    ca.OP_IF_ELSE_ZERO: lambda x, y: y if x else 0.0,
}  # fmt: skip


def _round(z: float, lin: float) -> float:
    return lin + U * (abs(z) + lin) + TINY


def _uncertain_zero(x: float, ex: float, what: str) -> float:
    """0.0, or :class:`_UncertainError` when ``x`` lies within its error ``ex`` of 0."""
    if ex > 0 and abs(x) <= ex:
        raise _UncertainError(f"{what}: operand {x:.3g} within its error {ex:.3g} of 0")
    return 0.0


def _unless(near: object, why: str) -> float:
    """0.0, or :class:`_UncertainError` when the operands are ``near`` a discontinuity:
    the float program may take another branch there and no small bound exists."""
    if near:
        raise _UncertainError(why)
    return 0.0


def _pow_bound(x: float, ex: float, y: float, ey: float, z: float, fn: _MathBound) -> float:
    if x <= 0 or x - ex <= 0:
        if x == 0 and ex == 0:
            return 0.0
        if x < 0 and ex == 0 and ey == 0:
            return fn("pow", z)
        raise _UncertainError("pow of a base within its error of 0 or negative")
    lx = abs(math.log(x))
    lin = abs(z) * (abs(y) * ex / (x - ex) + lx * ey)
    lin *= math.exp(min(lin / max(abs(z), 1e-300), 1.0))  # second-order safety
    return _round(z, lin) + fn("pow", z, abs(y) * lx)


def _fmod_bound(x: float, ex: float, y: float, ey: float) -> float:
    q = [math.trunc((x + sx * ex) / (y + sy * ey)) for sx in (-1, 1) for sy in (-1, 1)]
    return _unless((ex or ey) and len(set(q)) > 1, "fmod near a multiple") + ex + abs(q[0]) * ey


def _bounds(lib: Mapping[str, ErrorBound]) -> dict[int, _Bound]:
    """The error bound of each operation, (x, e_x, y, e_y, z) -> e_z, with the math
    library's bounds ``lib``; :class:`_UncertainError` where no small one exists."""

    def fn(name: str, z: float, growth_arg: float = 0.0) -> float:
        b = lib.get(name, LIBM_BOUND)  # ErrorBound's formula, in units of EPS
        return (b.ulps + b.growth * growth_arg) * EPS * abs(z) + b.absolute * EPS

    def integer(f: Callable[[float], int]) -> _Bound:
        why = "floor/ceil of a value within its error of an integer"
        return lambda x, ex, y, ey, z: _unless(ex and f(x - ex) != f(x + ex), why)

    def compare(x: float, ex: float, y: float, ey: float, z: float) -> float:
        if (ex or ey) and abs(x - y) <= ex + ey:
            raise _UncertainError(f"comparison of {x:.6g} and {y:.6g} within their errors")
        return 0.0

    def atan2(x: float, ex: float, y: float, ey: float, z: float) -> float:
        rmin = math.hypot(max(abs(x) - ex, 0), max(abs(y) - ey, 0))
        if rmin == 0 or (y < 0 and abs(x) <= ex):
            raise _UncertainError("atan2 near the origin or its branch cut")
        return _round(z, (ex + ey) / rmin) + fn("atan2", z)

    def log(base: float, ex: float, z: float) -> float:
        return (
            _unless(base - ex <= 0, "log of a value within its error of 0")
            + _round(z, math.log(base / (base - ex)))
            + fn("log", z)
        )

    rules: dict[int, _Bound] = {
        **dict.fromkeys((ca.OP_ASSIGN, ca.OP_NEG, ca.OP_FABS), lambda x, ex, y, ey, z: ex),
        ca.OP_TWICE: lambda x, ex, y, ey, z: 2 * ex,
        **dict.fromkeys((ca.OP_ADD, ca.OP_SUB), lambda x, ex, y, ey, z: _round(z, ex + ey)),
        ca.OP_MUL: lambda x, ex, y, ey, z: _round(z, abs(y) * ex + abs(x) * ey + ex * ey),
        ca.OP_SQ: lambda x, ex, y, ey, z: _round(z, 2 * abs(x) * ex + ex * ex),
        ca.OP_DIV: lambda x, ex, y, ey, z: (
            _uncertain_zero(y, ey, "division")
            + _unless(
                ey and abs(y) <= ey * (1 + 1e-12), "division by a value within its error of 0"
            )
            + _round(z, (ex + abs(z) * ey) / (abs(y) - ey))
        ),
        ca.OP_INV: lambda x, ex, y, ey, z: (
            _unless(ex and abs(x) <= ex * (1 + 1e-12), "inverse of a value within its error of 0")
            + _round(z, ex / (abs(x) * (abs(x) - ex)) if ex else 0.0)
        ),
        ca.OP_SQRT: lambda x, ex, y, ey, z: (
            _unless(ex and x - ex < 0 < x + ex, "sqrt of a value within its error of 0")
            + _round(z, ex / (math.sqrt(x) + math.sqrt(x - ex)) if ex else 0.0)
        ),
        **dict.fromkeys((ca.OP_FMIN, ca.OP_FMAX), lambda x, ex, y, ey, z: max(ex, ey)),
        ca.OP_SIN: lambda x, ex, y, ey, z: _round(z, min(ex, 2.0)) + fn("sin", z),
        ca.OP_COS: lambda x, ex, y, ey, z: _round(z, min(ex, 2.0)) + fn("cos", z),
        **dict.fromkeys(
            (ca.OP_ATAN, ca.OP_TANH, ca.OP_ASINH),
            lambda x, ex, y, ey, z: _round(z, ex) + fn("tanh", z),
        ),
        ca.OP_ERF: lambda x, ex, y, ey, z: _round(z, 2 / math.sqrt(math.pi) * ex) + fn("erf", z),
        ca.OP_EXP: lambda x, ex, y, ey, z: _round(z, abs(z) * math.expm1(ex)) + fn("exp", z),
        ca.OP_EXPM1: lambda x, ex, y, ey, z: _round(z, math.exp(x + ex) * ex) + fn("expm1", z),
        ca.OP_LOG: lambda x, ex, y, ey, z: log(x, ex, z),
        ca.OP_LOG1P: lambda x, ex, y, ey, z: log(1 + x, ex, z),
        **dict.fromkeys(
            (ca.OP_POW, ca.OP_CONSTPOW),
            lambda x, ex, y, ey, z: _pow_bound(x, ex, y, ey, z, fn),
        ),
        ca.OP_TAN: lambda x, ex, y, ey, z: (
            _unless(abs(math.cos(x)) <= ex, "tan near a pole")
            + _round(z, ex / (abs(math.cos(x)) - ex) ** 2)
            + fn("tan", z)
        ),
        **dict.fromkeys(
            (ca.OP_ASIN, ca.OP_ACOS),
            lambda x, ex, y, ey, z: (
                _unless(abs(x) + ex >= 1, "asin/acos near +-1")
                + _round(z, ex / math.sqrt(1 - (abs(x) + ex) ** 2))
                + fn("asin", z)
            ),
        ),
        ca.OP_ATAN2: atan2,
        **dict.fromkeys(
            (ca.OP_SINH, ca.OP_COSH),
            lambda x, ex, y, ey, z: _round(z, math.cosh(abs(x) + ex) * ex) + fn("sinh", z),
        ),
        ca.OP_HYPOT: lambda x, ex, y, ey, z: _round(z, ex + ey) + fn("hypot", z),
        ca.OP_SIGN: lambda x, ex, y, ey, z: _uncertain_zero(x, ex, "sign"),
        ca.OP_COPYSIGN: lambda x, ex, y, ey, z: _uncertain_zero(y, ey, "copysign") + ex,
        ca.OP_FLOOR: integer(math.floor),
        ca.OP_CEIL: integer(math.ceil),
        ca.OP_FMOD: lambda x, ex, y, ey, z: _fmod_bound(x, ex, y, ey),
        **dict.fromkeys((ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE), compare),
        ca.OP_NOT: lambda x, ex, y, ey, z: _uncertain_zero(x, ex, "logical not"),
        **dict.fromkeys(
            (ca.OP_AND, ca.OP_OR),
            lambda x, ex, y, ey, z: (
                _uncertain_zero(x, ex, "logical and/or") + _uncertain_zero(y, ey, "logical and/or")
            ),
        ),
        ca.OP_IF_ELSE_ZERO: lambda x, ex, y, ey, z: (
            _uncertain_zero(x, ex, "if_else condition") + (ey if x != 0 else 0.0)
        ),
    }
    return rules


#: the rule tables the walker replays, by math library
_RULES: dict[str, dict[int, Callable[..., _Float]]] = {
    m: {op: _rule(op, bounds[op]) for op in _PY}
    for m, bounds in (("portable", _bounds(PORTABLE_BOUNDS)), ("libm", _bounds({})))
}
