"""The portable float math library (``c/portable_math.c``) and what it promises.

A float kernel built with ``math="portable"`` calls ``symtdc_expf`` ... instead of the
platform's ``expf``; only the functions it uses are copied into it, as static functions.
The bounds below are what ``tests/test_codegen_math.py`` checks against double
precision, and what :mod:`codegen.rounding` assumes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from importlib import resources

from symtdc.codegen.errors import CodegenError

#: libm name (double spelling) -> portable function name
PORTABLE_FUNCTIONS: dict[str, str] = {
    "exp": "symtdc_expf",
    "log": "symtdc_logf",
    "pow": "symtdc_powf",
    "sin": "symtdc_sinf",
    "cos": "symtdc_cosf",
}


@dataclass(frozen=True)
class ErrorBound:
    """|computed - exact| <= ulps * ulp(|exact|) + growth * |y ln x| * ulp(|exact|) + absolute.

    ``growth`` is for pow only (the rounding of y ln x); ``absolute`` covers results
    near a zero of the function (sin and cos near k pi), in units of the float
    epsilon 2^-23.
    """

    ulps: float
    growth: float = 0.0
    absolute: float = 0.0


#: Bounds of the portable implementations, on their stated domains (tests check them).
PORTABLE_BOUNDS: dict[str, ErrorBound] = {
    "exp": ErrorBound(2.0),
    "log": ErrorBound(2.0),
    "pow": ErrorBound(3.0, growth=2.0),
    "sin": ErrorBound(2.0, absolute=0.01),
    "cos": ErrorBound(2.0, absolute=0.01),
}

#: Assumed bound of a platform libm (glibc, newlib) for any non-exact function.
LIBM_BOUND = ErrorBound(4.0, growth=0.0, absolute=0.5)


@cache
def _sections() -> dict[str, tuple[tuple[str, ...], str]]:
    text = resources.files("symtdc.codegen").joinpath("c/portable_math.c").read_text()
    parts = re.split(r"^/\* @section ", text, flags=re.MULTILINE)[1:]
    out: dict[str, tuple[tuple[str, ...], str]] = {}
    for part in parts:
        head, _, body = part.partition("*/")
        words = head.split()
        name = words[0]
        needs = tuple(words[words.index("@needs") + 1 :]) if "@needs" in words else ()
        out[name] = (needs, body.strip() + "\n")
    return out


def portable_source(functions: set[str]) -> str:
    """C source of the portable implementations of libm ``functions`` (double names).

    Raises
    ------
    CodegenError
        For a function the library does not provide.
    """
    missing = sorted(functions - set(PORTABLE_FUNCTIONS))
    if missing:
        raise CodegenError(
            f"portable float math has no {missing}; it provides {sorted(PORTABLE_FUNCTIONS)}. "
            "Export with math='libm' (CLI --math libm) to use the platform's float libm"
        )
    sections = _sections()
    order: list[str] = []

    def visit(name: str) -> None:
        if name in order:
            return
        for dep in sections[name][0]:
            visit(dep)
        order.append(name)

    for fn in sorted(functions):
        visit(fn + "f")  # the section of exp is expf ...
    return "".join(sections[s][1] + "\n" for s in order)
