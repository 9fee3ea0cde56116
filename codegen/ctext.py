"""A small C tokenizer, and the edits we make to CasADi's output.

``silence_unused_parameters`` makes it build with ``-Wextra -Werror``;
``require_all_pointers`` drops the NULL checks of its inputs and outputs; ``to_float``
makes a float build single precision through and through.

CasADi's generated C is regular: one function definition per block, the opening brace on
the signature line. The tokenizer keeps comments, strings and preprocessor lines whole,
so the rewrites touch code only.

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

import re
from dataclasses import dataclass

import numpy as np

from symtdc.codegen.errors import CodegenError
from symtdc.codegen.options import Math
from symtdc.codegen.portable import PORTABLE_FUNCTIONS

_TOKEN = re.compile(
    r"""
    (?P<comment>/\*.*?\*/|//[^\n]*)
  | (?P<pp>^[ \t]*\#(?:[^\n\\]|\\.)*)
  | (?P<string>"(?:[^"\\\n]|\\.)*"|'(?:[^'\\\n]|\\.)*')
  | (?P<number>(?:\d|\.\d)(?:[eEpP][+-]|[0-9A-Za-z_.])*)
  | (?P<ident>[A-Za-z_]\w*)
  | (?P<space>\s+)
  | (?P<punct>.)
    """,
    re.VERBOSE | re.DOTALL | re.MULTILINE,
)


@dataclass(frozen=True)
class Token:
    """One token: ``kind`` is comment, pp, string, number, ident, space or punct."""

    kind: str
    text: str


def tokenize(source: str) -> list[Token]:
    """Split C source into tokens; joining their texts gives ``source`` back."""
    return [Token(m.lastgroup or "punct", m.group()) for m in _TOKEN.finditer(source)]


def join(tokens: list[Token]) -> str:
    """The source text of a token list."""
    return "".join(t.text for t in tokens)


def _code(tokens: list[Token], i: int) -> int:
    """Index of the next token at or after ``i`` that is not space or comment."""
    while i < len(tokens) and tokens[i].kind in ("space", "comment"):
        i += 1
    return i


def _match(tokens: list[Token], i: int, open_: str, close: str) -> int:
    """Index of the bracket that closes the one at ``i``."""
    depth = 0
    for j in range(i, len(tokens)):
        if tokens[j].text == open_:
            depth += 1
        elif tokens[j].text == close:
            depth -= 1
            if depth == 0:
                return j
    raise ValueError(f"unbalanced {open_!r} in C source")


def _param_names(params: list[Token]) -> list[str]:
    names, part = [], []
    for t in [*params, Token("punct", ",")]:
        if t.text == ",":
            idents = [p.text for p in part if p.kind == "ident"]
            if idents and idents != ["void"]:
                names.append(idents[-1])
            part = []
        elif t.kind not in ("space", "comment"):
            part.append(t)
    return names


def silence_unused_parameters(source: str) -> str:
    """Add ``(void)name;`` for every parameter a function definition does not use.

    CasADi's functions take ``(arg, res, iw, w, mem)`` whether they need them or not,
    which ``-Wextra -Werror`` rejects. Only top-level definitions are touched.
    """
    toks = tokenize(source)
    out: list[Token] = []
    i, depth = 0, 0
    linkage: list[int] = []  # depths of extern "C" { ... } blocks, which are not bodies
    while i < len(toks):
        t = toks[i]
        if t.kind == "string" and t.text == '"C"':
            b = _code(toks, i + 1)
            if b < len(toks) and toks[b].text == "{":
                out.extend(toks[i : b + 1])
                linkage.append(depth)
                i = b + 1
                continue
        if t.text == "}" and linkage and linkage[-1] == depth:
            linkage.pop()
            out.append(t)
            i += 1
            continue
        if depth == 0 and t.kind == "ident":
            j = _code(toks, i + 1)
            if j < len(toks) and toks[j].text == "(":
                k = _match(toks, j, "(", ")")
                b = _code(toks, k + 1)
                if b < len(toks) and toks[b].text == "{":
                    end = _match(toks, b, "{", "}")
                    used = {x.text for x in toks[b + 1 : end] if x.kind == "ident"}
                    unused = [n for n in _param_names(toks[j + 1 : k]) if n not in used]
                    out.extend(toks[i : b + 1])
                    if unused:
                        out.append(Token("space", " " + " ".join(f"(void){n};" for n in unused)))
                    i = b + 1
                    depth = 1
                    continue
        if t.text == "{":
            depth += 1
        elif t.text == "}":
            depth -= 1
        out.append(t)
        i += 1
    return join(out)


_ARG_READ = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_RES_WRITE = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]")


def require_all_pointers(source: str) -> tuple[str, int]:
    """Drop the NULL checks of every input read and output write.

    CasADi's generated function treats a NULL input as zeros and skips a NULL output:
    each read is ``arg[i]? arg[i][j] : 0`` and each write ``if (res[i]!=0) res[i][j]=``.
    Our C API always passes every pointer, so the checks are dead code; on a
    Cortex-M4F they cost about a quarter of the kernel's flash and a tenth of its
    instructions. After this edit the kernel requires every pointer (documented in
    the generated README). Returns the new text and the number of checks removed.
    """
    out, reads = _ARG_READ.subn(r"arg[\1][\2]", source)
    out, writes = _RES_WRITE.subn(r"res[\1]", out)
    return out, reads + writes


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
