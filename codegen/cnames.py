"""C identifiers from controller and layout names."""

from __future__ import annotations

import re

from symtdc.codegen.errors import CodegenError

#: C99 keywords and names our generated code defines, which no field may take.
C_KEYWORDS: frozenset[str] = frozenset(
    "auto break case char const continue default do double else enum extern float for "
    "goto if inline int long register restrict return short signed sizeof static struct "
    "switch typedef union unsigned void volatile while _Bool _Complex _Imaginary".split()
)


def c_identifier(name: str) -> str:
    """``name`` with every character that is not a letter, digit or ``_`` made ``_``.

    Raises
    ------
    CodegenError
        If nothing usable is left, or the result is a C keyword.
    """
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if ident and ident[0].isdigit():
        ident = "_" + ident
    if not ident or ident in C_KEYWORDS or not re.search(r"[A-Za-z0-9]", ident):
        raise CodegenError(f"cannot make a C identifier from {name!r}")
    return ident


def field_identifiers(names: tuple[str, ...], what: str) -> tuple[str, ...]:
    """C member names of layout fields; two fields that collide are an error."""
    idents = tuple(c_identifier(n) for n in names)
    if len(set(idents)) != len(idents):
        raise CodegenError(f"{what}: field names {list(names)} collide as C names {list(idents)}")
    return idents
