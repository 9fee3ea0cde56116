"""Export options, validated when they are made, and C identifiers from names."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal, get_args

from symtdc.codegen.errors import CodegenError
from symtdc.controllers import controller_spec
from symtdc.options import option

Real = Literal["double", "float"]
REALS: tuple[str, ...] = get_args(Real)
Math = Literal["portable", "libm"]
MATHS: tuple[str, ...] = get_args(Math)
Target = Literal["host", "cortex-m4f"]
TARGETS: tuple[str, ...] = get_args(Target)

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


def default_measurement(controller: str) -> str:
    """What an export of ``controller`` reads by default: the ``measurement`` column of
    its row of the controller table (:class:`~symtdc.controllers.ControllerSpec`),
    ``"difference"`` (encoders only, q) for velocity-free, ``"ideal"`` otherwise; the
    same column is ``symtdc tune``'s default."""
    return controller_spec(controller).measurement


@dataclass(frozen=True)
class ExportOptions:
    """How a controller is exported to C.

    Parameters
    ----------
    real
        ``"double"`` or ``"float"``: the one floating-point type of every value, literal
        and math call in the generated code.
    bake_gains
        Substitute the gain vector p as constants (CasADi folds them into the
        expression graph); the step then ignores its params argument.
    math
        Float builds only. ``"portable"`` (default): transcendental functions (exp, log,
        pow, sin, cos) come from small float implementations emitted into the kernel,
        so host and MCU compute the same bits. ``"libm"``: the platform's ``expf``,
        ``powf`` ... Double builds always use libm.
    prefix
        C prefix of every exported name; the controller name made a C identifier
        (``velocity-free`` -> ``velocity_free``) when ``None``.
    """

    real: Real = option("double", choices=REALS, help="floating-point type")
    bake_gains: bool = option(
        False, kind="switch",
        help="gains (from --gains and --set) as constants instead of run-time params",
    )  # fmt: skip
    math: Math = option(
        "portable", choices=MATHS,
        help="float only: our portable exp/log/pow/sin/cos (same bits everywhere) or the "
        "platform libm",
    )  # fmt: skip
    prefix: str | None = option(None, help="C prefix (default: the controller name)")

    def __post_init__(self) -> None:
        for name, value, known in (("real", self.real, REALS), ("math", self.math, MATHS)):
            if value not in known:
                raise CodegenError(f"{name}: unknown {value!r}; expected one of {list(known)}")
        if self.real == "double" and self.math != "portable":
            raise CodegenError("math: only float builds choose their math; double uses libm")
        if not isinstance(self.bake_gains, bool):
            raise CodegenError(f"bake_gains: expected True or False, got {self.bake_gains!r}")
        if self.prefix is not None and c_identifier(self.prefix) != self.prefix:
            raise CodegenError(
                f"prefix: {self.prefix!r} is not a C identifier (letters, digits, '_', "
                "not starting with a digit, not a keyword)"
            )

    @property
    def is_float(self) -> bool:
        """True for single precision."""
        return self.real == "float"

    @property
    def portable_math(self) -> bool:
        """True when the kernel carries its own float math functions."""
        return self.is_float and self.math == "portable"

    def tag(self) -> str:
        """Short label such as ``float-runtime`` for reports and folder names."""
        return f"{self.real}-{'baked' if self.bake_gains else 'runtime'}"
