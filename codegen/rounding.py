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
from the algorithm, instead of a number picked by hand.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtdc.codegen.errors import CodegenError
from symtdc.codegen.kernel import as_sx
from symtdc.codegen.options import Math
from symtdc.codegen.portable import LIBM_BOUND, PORTABLE_BOUNDS, ErrorBound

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
                    same = got[j] == f[j] or (math.isnan(got[j]) and math.isnan(f[j]))
                    if not same:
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


def _fn_error(bound: ErrorBound, z: float, growth_arg: float = 0.0) -> float:
    return (bound.ulps + bound.growth * growth_arg) * EPS * abs(z) + bound.absolute * EPS


def _f32(x: float) -> float:
    with np.errstate(over="ignore"):
        return float(np.float32(x))


class _UncertainError(Exception):
    pass


#: operations that are one correct rounding (or exact) in IEEE 754
IEEE_OPS: frozenset[int] = frozenset(
    (
        ca.OP_ASSIGN,
        ca.OP_ADD,
        ca.OP_SUB,
        ca.OP_MUL,
        ca.OP_DIV,
        ca.OP_NEG,
        ca.OP_FABS,
        ca.OP_SQ,
        ca.OP_TWICE,
        ca.OP_INV,
        ca.OP_SQRT,
        ca.OP_FMIN,
        ca.OP_FMAX,
        ca.OP_SIGN,
        ca.OP_COPYSIGN,
        ca.OP_FLOOR,
        ca.OP_CEIL,
        ca.OP_FMOD,
        ca.OP_LT,
        ca.OP_LE,
        ca.OP_EQ,
        ca.OP_NE,
        ca.OP_NOT,
        ca.OP_AND,
        ca.OP_OR,
        ca.OP_IF_ELSE_ZERO,
    )
)
#: operations with a discrete result: a different float result is another branch
DISCRETE_OPS: frozenset[int] = frozenset(
    (
        ca.OP_SIGN,
        ca.OP_LT,
        ca.OP_LE,
        ca.OP_EQ,
        ca.OP_NE,
        ca.OP_NOT,
        ca.OP_AND,
        ca.OP_OR,
        ca.OP_FLOOR,
        ca.OP_CEIL,
    )
)
_UNARY = frozenset(
    (
        ca.OP_ASSIGN,
        ca.OP_NEG,
        ca.OP_FABS,
        ca.OP_SQ,
        ca.OP_TWICE,
        ca.OP_INV,
        ca.OP_SQRT,
        ca.OP_SIGN,
        ca.OP_FLOOR,
        ca.OP_CEIL,
        ca.OP_NOT,
    )
)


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
    lib = PORTABLE_BOUNDS if math_lib == "portable" else {}
    ins = [np.asarray(x, dtype=float).ravel() for x in inputs]
    nw = fn.sz_w()
    v, f, e = [0.0] * nw, [0.0] * nw, [0.0] * nw
    exact = [True] * nw
    shapes = [fn.numel_out(i) for i in range(fn.n_out())]
    out_v = [np.zeros(m) for m in shapes]
    out_f = [np.zeros(m) for m in shapes]
    out_e = [np.zeros(m) for m in shapes]
    out_x = [np.zeros(m, dtype=bool) for m in shapes]
    reason = None
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        i_in = fn.instruction_input(k)
        o = fn.instruction_output(k)[0]
        if op == ca.OP_INPUT:
            x = float(ins[i_in[0]][i_in[1]])
            v[o], f[o], exact[o] = x, _f32(x), True
            e[o] = abs(x - f[o])
            continue
        if op == ca.OP_CONST:
            c = float(fn.instruction_constant(k))
            v[o], f[o], exact[o] = c, _f32(c), True
            e[o] = abs(c - f[o])
            continue
        if op == ca.OP_OUTPUT:
            a = i_in[0]
            j = fn.instruction_output(k)
            out_v[j[0]][j[1]], out_f[j[0]][j[1]] = v[a], f[a]
            out_e[j[0]][j[1]], out_x[j[0]][j[1]] = e[a], exact[a]
            continue
        a = i_in[0]
        b = i_in[1] if len(i_in) > 1 and op not in _UNARY else a
        x, fx, ex = v[a], f[a], e[a]
        y, fy, ey = (v[b], f[b], e[b]) if b != a or op not in _UNARY else (0.0, 0.0, 0.0)
        z = _value(op, x, y)
        fz = _f32(_value(op, fx, fy))
        used_exact = exact[a] and (
            op in _UNARY or exact[b] or (op == ca.OP_IF_ELSE_ZERO and not fx)
        )
        try:
            if op in IEEE_OPS and used_exact:
                if op in DISCRETE_OPS and not _same(z, fz):
                    raise _UncertainError(f"the float operands take the other branch ({z} vs {fz})")
                if op == ca.OP_IF_ELSE_ZERO and bool(x) != bool(fx):
                    raise _UncertainError("the float if_else condition differs from the double one")
                ez = 0.0 if _same(z, fz) else abs(fz - z)
                is_exact = True
            else:
                z, ez = _step(op, x, ex, y, ey, lib)
                is_exact = False
        except _UncertainError as why:
            reason = reason or f"instruction {k}: {why}"
            ez, is_exact = math.inf, False
        if math.isfinite(z) and not (abs(z) + ez <= FLOAT_MAX and math.isfinite(fz)):
            reason = reason or f"instruction {k}: |value| {abs(z):.3g} may overflow float"
        v[o], f[o], e[o], exact[o] = z, fz, ez, is_exact
    return FloatBound(out_v, out_f, out_e, out_x, reason)


def _value(op: int, x: float, y: float) -> float:
    """The double value of one operation, with CasADi's conventions (sign(0) = 0,
    comparisons give 1.0 or 0.0, if_else_zero(c, x) = x if c else 0)."""
    try:
        return float(_PY[op](x, y))
    except ZeroDivisionError:
        return math.copysign(math.inf, x) * math.copysign(1.0, y) if x else math.nan
    except (ValueError, OverflowError):
        return math.nan if op not in (ca.OP_EXP, ca.OP_SINH, ca.OP_COSH, ca.OP_POW) else math.inf


def _pow(x: float, y: float) -> float:
    return math.pow(x, y)


_PY = {
    ca.OP_ASSIGN: lambda x, y: x,
    ca.OP_ADD: lambda x, y: x + y,
    ca.OP_SUB: lambda x, y: x - y,
    ca.OP_MUL: lambda x, y: x * y,
    ca.OP_DIV: lambda x, y: x / y,
    ca.OP_NEG: lambda x, y: -x,
    ca.OP_FABS: lambda x, y: abs(x),
    ca.OP_SQ: lambda x, y: x * x,
    ca.OP_TWICE: lambda x, y: 2 * x,
    ca.OP_INV: lambda x, y: 1 / x,
    ca.OP_SQRT: lambda x, y: math.sqrt(x),
    ca.OP_EXP: lambda x, y: math.exp(x),
    ca.OP_LOG: lambda x, y: math.log(x) if x > 0 else (-math.inf if x == 0 else math.nan),
    ca.OP_POW: _pow,
    ca.OP_CONSTPOW: _pow,
    ca.OP_SIN: lambda x, y: math.sin(x),
    ca.OP_COS: lambda x, y: math.cos(x),
    ca.OP_TAN: lambda x, y: math.tan(x),
    ca.OP_ASIN: lambda x, y: math.asin(x),
    ca.OP_ACOS: lambda x, y: math.acos(x),
    ca.OP_ATAN: lambda x, y: math.atan(x),
    ca.OP_ATAN2: lambda x, y: math.atan2(x, y),
    ca.OP_SINH: lambda x, y: math.sinh(x),
    ca.OP_COSH: lambda x, y: math.cosh(x),
    ca.OP_TANH: lambda x, y: math.tanh(x),
    ca.OP_ASINH: lambda x, y: math.asinh(x),
    ca.OP_ERF: lambda x, y: math.erf(x),
    ca.OP_EXPM1: lambda x, y: math.expm1(x),
    ca.OP_LOG1P: lambda x, y: math.log1p(x),
    ca.OP_HYPOT: lambda x, y: math.hypot(x, y),
    ca.OP_FMIN: lambda x, y: y if math.isnan(x) else (x if math.isnan(y) else min(x, y)),
    ca.OP_FMAX: lambda x, y: y if math.isnan(x) else (x if math.isnan(y) else max(x, y)),
    ca.OP_SIGN: lambda x, y: (x > 0) - (x < 0) if not math.isnan(x) else x,
    ca.OP_COPYSIGN: math.copysign,
    ca.OP_FLOOR: lambda x, y: math.floor(x),
    ca.OP_CEIL: lambda x, y: math.ceil(x),
    ca.OP_FMOD: math.fmod,
    ca.OP_LT: lambda x, y: float(x < y),
    ca.OP_LE: lambda x, y: float(x <= y),
    ca.OP_EQ: lambda x, y: float(x == y),
    ca.OP_NE: lambda x, y: float(x != y),
    ca.OP_NOT: lambda x, y: float(not x),
    ca.OP_AND: lambda x, y: float(bool(x) and bool(y)),
    ca.OP_OR: lambda x, y: float(bool(x) or bool(y)),
    ca.OP_IF_ELSE_ZERO: lambda x, y: y if x else 0.0,
}


def _round(z: float, lin: float) -> float:
    return lin + U * (abs(z) + lin) + TINY


def _uncertain_zero(x: float, ex: float, what: str) -> None:
    if ex > 0 and abs(x) <= ex:
        raise _UncertainError(f"{what}: operand {x:.3g} within its error {ex:.3g} of 0")


def _step(
    op: int, x: float, ex: float, y: float, ey: float, lib: dict[str, ErrorBound]
) -> tuple[float, float]:
    """Value and error bound of one operation."""
    if op not in _PY:
        names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
        raise CodegenError(f"no rounding rule for CasADi operation {names.get(op, op)}")
    z = _value(op, x, y)

    def fn_bound(name: str, growth_arg: float = 0.0) -> float:
        return _fn_error(lib.get(name, LIBM_BOUND), z, growth_arg)

    if op in (ca.OP_ASSIGN, ca.OP_NEG, ca.OP_FABS):
        return z, ex
    if op == ca.OP_TWICE:
        return z, 2 * ex
    if op in (ca.OP_ADD, ca.OP_SUB):
        return z, _round(z, ex + ey)
    if op == ca.OP_MUL:
        return z, _round(z, abs(y) * ex + abs(x) * ey + ex * ey)
    if op == ca.OP_SQ:
        return z, _round(z, 2 * abs(x) * ex + ex * ex)
    if op == ca.OP_DIV:
        _uncertain_zero(y, ey, "division")
        if ey and abs(y) <= ey * (1 + 1e-12):
            raise _UncertainError("division by a value within its error of 0")
        return z, _round(z, (ex + abs(z) * ey) / (abs(y) - ey))
    if op == ca.OP_INV:
        if ex and abs(x) <= ex * (1 + 1e-12):
            raise _UncertainError("inverse of a value within its error of 0")
        return z, _round(z, ex / (abs(x) * (abs(x) - ex)) if ex else 0.0)
    if op == ca.OP_SQRT:
        if ex and x - ex < 0 < x + ex:
            raise _UncertainError("sqrt of a value within its error of 0")
        lin = ex / (math.sqrt(x) + math.sqrt(x - ex)) if ex else 0.0
        return z, _round(z, lin)
    if op in (ca.OP_FMIN, ca.OP_FMAX):
        return z, max(ex, ey)
    if op in (ca.OP_SIN, ca.OP_COS):
        name = "sin" if op == ca.OP_SIN else "cos"
        return z, _round(z, min(ex, 2.0)) + fn_bound(name)
    if op in (ca.OP_ATAN, ca.OP_TANH, ca.OP_ASINH):
        return z, _round(z, ex) + fn_bound("tanh")
    if op == ca.OP_ERF:
        return z, _round(z, 2 / math.sqrt(math.pi) * ex) + fn_bound("erf")
    if op == ca.OP_EXP:
        return z, _round(z, abs(z) * math.expm1(ex)) + fn_bound("exp")
    if op == ca.OP_EXPM1:
        return z, _round(z, math.exp(x + ex) * ex) + fn_bound("expm1")
    if op in (ca.OP_LOG, ca.OP_LOG1P):
        base = x if op == ca.OP_LOG else 1 + x
        if base - ex <= 0:
            raise _UncertainError("log of a value within its error of 0")
        return z, _round(z, math.log(base / (base - ex))) + fn_bound("log")
    if op in (ca.OP_POW, ca.OP_CONSTPOW):
        if x <= 0 or x - ex <= 0:
            if x == 0 and ex == 0:
                return z, 0.0
            if x < 0 and ex == 0 and ey == 0:
                return z, fn_bound("pow")
            raise _UncertainError("pow of a base within its error of 0 or negative")
        lx = abs(math.log(x))
        lin = abs(z) * (abs(y) * ex / (x - ex) + lx * ey)
        lin *= math.exp(min(lin / max(abs(z), 1e-300), 1.0))  # second-order safety
        return z, _round(z, lin) + fn_bound("pow", abs(y) * lx)
    if op == ca.OP_TAN:
        c = math.cos(x)
        if abs(c) <= ex:
            raise _UncertainError("tan near a pole")
        return z, _round(z, ex / (abs(c) - ex) ** 2) + fn_bound("tan")
    if op in (ca.OP_ASIN, ca.OP_ACOS):
        if abs(x) + ex >= 1:
            raise _UncertainError("asin/acos near +-1")
        return z, _round(z, ex / math.sqrt(1 - (abs(x) + ex) ** 2)) + fn_bound("asin")
    if op == ca.OP_ATAN2:
        rmin = math.hypot(max(abs(x) - ex, 0), max(abs(y) - ey, 0))
        if rmin == 0 or (y < 0 and abs(x) <= ex):
            raise _UncertainError("atan2 near the origin or its branch cut")
        return z, _round(z, (ex + ey) / rmin) + fn_bound("atan2")
    if op in (ca.OP_SINH, ca.OP_COSH):
        return z, _round(z, math.cosh(abs(x) + ex) * ex) + fn_bound("sinh")
    if op == ca.OP_HYPOT:
        return z, _round(z, ex + ey) + fn_bound("hypot")
    if op == ca.OP_SIGN:
        _uncertain_zero(x, ex, "sign")
        return z, 0.0
    if op == ca.OP_COPYSIGN:
        _uncertain_zero(y, ey, "copysign")
        return z, ex
    if op in (ca.OP_FLOOR, ca.OP_CEIL):
        f = math.floor if op == ca.OP_FLOOR else math.ceil
        if ex and f(x - ex) != f(x + ex):
            raise _UncertainError("floor/ceil of a value within its error of an integer")
        return z, 0.0
    if op == ca.OP_FMOD:
        q = [math.trunc((x + sx * ex) / (y + sy * ey)) for sx in (-1, 1) for sy in (-1, 1)]
        if (ex or ey) and len(set(q)) > 1:
            raise _UncertainError("fmod near a multiple")
        return z, ex + abs(q[0]) * ey
    if op in (ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE):
        if (ex or ey) and abs(x - y) <= ex + ey:
            raise _UncertainError(f"comparison of {x:.6g} and {y:.6g} within their errors")
        return z, 0.0
    if op == ca.OP_NOT:
        _uncertain_zero(x, ex, "logical not")
        return z, 0.0
    if op in (ca.OP_AND, ca.OP_OR):
        _uncertain_zero(x, ex, "logical and/or")
        _uncertain_zero(y, ey, "logical and/or")
        return z, 0.0
    if op == ca.OP_IF_ELSE_ZERO:
        _uncertain_zero(x, ex, "if_else condition")
        return z, ey if x != 0 else 0.0
    raise CodegenError(f"no rounding rule for CasADi operation {op}")
