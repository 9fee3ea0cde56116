"""Single precision through and through: rewrite CasADi's C for ``float``.

CasADi's ``casadi_real=float`` option only changes the type of its variables. The
literals it prints (``5.0000000000000000e-01``) stay double, so ``a * 0.5`` promotes
``a`` to double, and it calls the double libm (``sin``, ``fmax``, ``pow``). On a
Cortex-M4F, whose FPU is single precision only, each of those becomes a soft-float
library call (``__aeabi_dmul``, ``sin``). This module rewrites the C text, token by
token (comments, strings and preprocessor lines untouched):

* every floating literal becomes the nearest float, printed so that it reads back
  exactly, with an ``f`` suffix; a literal beyond the float range is an error;
* every call of a C99 ``<math.h>`` function takes its float variant: ``fabs`` ->
  ``fabsf`` ...; with ``math="portable"`` the transcendental ones (exp, log, pow, sin,
  cos) call the kernel's own float implementations (:mod:`codegen.portable`) instead;
* any remaining ``double`` in the code is an error.

The build then proves it: float kernels compile with ``-Wdouble-promotion -Werror``,
and ``nm`` finds no ``__aeabi_d*`` helper and no double libm symbol in the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symtdc.codegen.ctext import Token, _code, join, tokenize
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.options import Math
from symtdc.codegen.portable import PORTABLE_FUNCTIONS

#: C99 math functions whose float result is exact (correctly rounded by IEEE 754), so
#: every conforming libm returns the same bits.
EXACT_FUNCTIONS: frozenset[str] = frozenset(
    "fabs fmin fmax sqrt floor ceil trunc round rint nearbyint fmod remainder copysign "
    "fdim ldexp scalbn frexp nextafter".split()
)
#: C99 math functions whose result depends on the libm implementation.
APPROX_FUNCTIONS: frozenset[str] = frozenset(
    "acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 "
    "log log10 log1p log2 cbrt hypot pow erf erfc lgamma tgamma".split()
)
MATH_FUNCTIONS: frozenset[str] = EXACT_FUNCTIONS | APPROX_FUNCTIONS
FLOAT_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class FloatSource:
    """C text rewritten for float, and what the rewrite found.

    Attributes
    ----------
    source
        The rewritten C text.
    functions
        Double libm names the text called (``{"pow", "fabs"}``).
    portable
        Of those, the ones now calling portable implementations.
    """

    source: str
    functions: frozenset[str]
    portable: frozenset[str]


def is_float_literal(text: str) -> bool:
    """True for a decimal floating constant without suffix (``1.``, ``2.5e-03``)."""
    low = text.lower()
    if low.startswith("0x") or low[-1:] in ("f", "l"):
        return False
    return "." in low or "e" in low


def float_literal(text: str) -> str:
    """The float spelling of a double literal: the nearest float, read back exactly.

    Raises
    ------
    CodegenError
        If the value is beyond the float range.
    """
    value = float(text)
    with np.errstate(over="ignore"):
        f32 = np.float32(value)
    if not np.isfinite(f32) or abs(value) > FLOAT_MAX:
        raise CodegenError(
            f"constant {text} is beyond the float range (|x| <= {FLOAT_MAX:.7g}); "
            "export with real='double'"
        )
    return np.format_float_scientific(f32, unique=True, exp_digits=2) + "f"


def math_call(toks: list[Token], i: int) -> bool:
    """Token ``i`` of ``toks`` calls a C99 math function (its double spelling)."""
    if toks[i].kind != "ident" or toks[i].text not in MATH_FUNCTIONS:
        return False
    j = _code(toks, i + 1)
    return j < len(toks) and toks[j].text == "("


def to_float(source: str, math: Math = "portable") -> FloatSource:
    """Rewrite C ``source`` so that it is single precision only (module docstring).

    Raises
    ------
    CodegenError
        For a literal beyond the float range, a ``double`` left in the code, or (with
        ``math="portable"``) a transcendental function the portable library lacks.
    """
    toks = tokenize(source)
    out: list[Token] = []
    used: set[str] = set()
    portable: set[str] = set()
    for i, t in enumerate(toks):
        if t.kind == "number" and is_float_literal(t.text):
            t = Token("number", float_literal(t.text))
        elif t.kind == "ident" and t.text == "double":
            raise CodegenError("the generated C declares a double; it cannot be made float")
        elif math_call(toks, i):
            used.add(t.text)
            if math == "portable" and t.text in APPROX_FUNCTIONS:
                if t.text not in PORTABLE_FUNCTIONS:
                    raise CodegenError(
                        f"the kernel calls {t.text}(), which portable float math does "
                        f"not provide (it has {sorted(PORTABLE_FUNCTIONS)}); export "
                        "with math='libm' (CLI --math libm)"
                    )
                portable.add(t.text)
                t = Token("ident", PORTABLE_FUNCTIONS[t.text])
            else:
                t = Token("ident", t.text + "f")
        out.append(t)
    return FloatSource(join(out), frozenset(used), frozenset(portable))
