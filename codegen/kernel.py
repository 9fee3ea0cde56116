"""The CasADi part of an export: the kernel Function and its generated C.

The kernel is the controller's step as one SX Function with common subexpressions
merged, named ``<prefix>_kernel`` so that it never collides with the C API's
``<prefix>_step``. With baked gains its inputs are (z, y, r) and p is folded in as
constants. Its C comes from CasADi's code generator (``casadi_int=int``, static
helpers), then :func:`codegen.ctext.silence_unused_parameters`,
:func:`codegen.ctext.require_all_pointers` (the kernel then needs every argument and
result pointer, which the C API always passes) and, for float,
:func:`codegen.ctext.to_float`.
"""

from __future__ import annotations

import collections
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from symtdc.codegen import ctext
from symtdc.codegen.capi import PACKAGE
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.options import Math, Real
from symtdc.codegen.portable import portable_source
from symtdc.instructions import OP_NAMES, program
from symtdc.toolchain import render

_NOT_ARITHMETIC = {"input", "output", "const", "parameter", "assign"}


@dataclass(frozen=True)
class WorkSizes:
    """Sizes of CasADi's work vectors, fixed at generation time.

    Attributes
    ----------
    arg, res
        Number of input and output pointers.
    iw, w
        Integer and real work entries.
    """

    arg: int
    res: int
    iw: int
    w: int


@dataclass(frozen=True)
class OpCount:
    """Operation count of an SX Function.

    Attributes
    ----------
    instructions
        All instructions of its algorithm (inputs, outputs, constants included).
    arithmetic
        Instructions that compute something (no input, output, constant or copy).
    by_op
        Count per CasADi operation name (``mul``, ``fabs`` ...).
    """

    instructions: int
    arithmetic: int
    by_op: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class KernelSource:
    """Generated C of one kernel Function.

    Attributes
    ----------
    name
        C name of the kernel function (and prefix of CasADi's helpers).
    function
        The SX Function that was generated.
    source, header
        Text of ``<name>.c`` and ``<name>.h``.
    sizes
        Work vector sizes.
    ops
        Operation count of ``function``.
    math_functions
        libm functions the C calls (double spelling), after the float rewrite.
    portable
        Of those, the ones implemented in the kernel itself.
    """

    name: str
    function: ca.Function
    source: str
    header: str
    sizes: WorkSizes
    ops: OpCount
    math_functions: frozenset[str]
    portable: frozenset[str]


def as_sx(fn: ca.Function) -> ca.Function:
    """``fn`` as an SX Function (expanded if it is MX).

    Raises
    ------
    CodegenError
        If it cannot be expanded (it calls something without an SX form).
    """
    if fn.is_a("SXFunction"):
        return fn
    try:
        return fn.expand()
    except RuntimeError as exc:
        raise CodegenError(
            f"{fn.name()}: cannot expand to SX for code generation ({str(exc).strip()[-200:]})"
        ) from None


def kernel_function(
    fn: ca.Function,
    name: str,
    fixed: dict[str, np.ndarray] | None = None,
) -> ca.Function:
    """The Function to generate: ``fn`` as SX with CSE, renamed, some inputs fixed.

    Parameters
    ----------
    fn
        Any Function with named inputs and outputs.
    name
        New name.
    fixed
        Values of inputs to substitute as constants (by input name); they are dropped
        from the inputs.
    """
    sx = as_sx(fn)
    fixed = fixed or {}
    unknown = sorted(set(fixed) - set(sx.name_in()))
    if unknown:
        raise CodegenError(f"{fn.name()}: no inputs {unknown}; it has {sx.name_in()}")
    syms = sx.sx_in()
    args: list[ca.SX | ca.DM] = []
    keep_syms, keep_names = [], []
    for i, iname in enumerate(sx.name_in()):
        if iname in fixed:
            value = np.asarray(fixed[iname], dtype=float).ravel()
            if value.size != sx.numel_in(i):
                raise CodegenError(
                    f"{fn.name()}: fixed input {iname!r} needs {sx.numel_in(i)} values, "
                    f"got {value.size}"
                )
            args.append(ca.DM(value).reshape(sx.size_in(i)))
        else:
            args.append(syms[i])
            keep_syms.append(syms[i])
            keep_names.append(iname)
    outs = sx.call(args)
    return ca.Function(name, keep_syms, outs, keep_names, sx.name_out(), {"cse": True})


def op_count(fn: ca.Function) -> OpCount:
    """Count the instructions of an SX Function by operation."""
    code = program(as_sx(fn)).code
    names = (OP_NAMES[op][3:].lower() if op in OP_NAMES else str(op) for op, *_ in code)
    counts = collections.Counter(names)
    arithmetic = sum(v for k, v in counts.items() if k not in _NOT_ARITHMETIC)
    return OpCount(len(code), arithmetic, dict(sorted(counts.items())))


def generate_kernel(fn: ca.Function, real: Real, math: Math = "portable") -> KernelSource:
    """Generate C for the kernel Function ``fn`` (its name names the C function).

    Raises
    ------
    CodegenError
        If the float rewrite fails (:func:`codegen.ctext.to_float`).
    """
    name = fn.name()
    opts = {
        "casadi_real": real,
        "casadi_int": "int",
        "with_header": True,
        "static_aux": True,
        "with_export": False,
    }
    with tempfile.TemporaryDirectory(prefix="symtdc-cg-") as tmp:
        cg = ca.CodeGenerator(name, opts)
        cg.add(fn)
        cg.generate(str(Path(tmp)) + "/")
        source = (Path(tmp) / f"{name}.c").read_text()
        header = (Path(tmp) / f"{name}.h").read_text()
    source = ctext.silence_unused_parameters(source)
    source, _ = ctext.require_all_pointers(source)
    used: frozenset[str] = frozenset()
    portable: frozenset[str] = frozenset()
    if real == "float":
        fsrc = ctext.to_float(source, math)
        source, used, portable = fsrc.source, fsrc.functions, fsrc.portable
        header = ctext.to_float(header, math).source
        if portable:
            source = _insert_after_math_include(source, portable_source(set(portable)))
    else:
        toks = ctext.tokenize(source)
        used = frozenset(t.text for i, t in enumerate(toks) if ctext.math_call(toks, i))
    sizes = _declared_sizes(header, name)
    return KernelSource(name, fn, source, header, sizes, op_count(fn), used, portable)


def _directives(text: str) -> list[tuple[int, tuple[str, ...]]]:
    """The preprocessor lines of C ``text``: (offset of the line's end, its words)."""
    out, at = [], 0
    for t in ctext.tokenize(text):
        at += len(t.text)
        if t.kind == "pp":
            out.append((at, tuple(t.text.strip().lstrip("#").split())))
    return out


def _declared_sizes(header: str, name: str) -> WorkSizes:
    """Work sizes as the generated header declares them (``<name>_SZ_W`` ...)."""
    defined = {w[1]: w[2] for _, w in _directives(header) if len(w) == 3 and w[0] == "define"}
    keys = [f"{name}_SZ_{k}" for k in ("ARG", "RES", "IW", "W")]
    for key in keys:
        if not defined.get(key, "").isdigit():
            raise CodegenError(f"CasADi's header for {name} does not declare {key}")
    return WorkSizes(*(int(defined[key]) for key in keys))


def _insert_after_math_include(source: str, code: str) -> str:
    """``code`` (portable math) placed after the line of CasADi's C that includes math.h."""
    ends = [at for at, w in _directives(source) if w == ("include", "<math.h>")]
    if not ends or source[ends[0] : ends[0] + 1] != "\n":
        raise CodegenError("CasADi's C does not include <math.h> to place portable math after")
    at = ends[0] + 1
    return source[:at] + render(PACKAGE, "portable_math.c.j2", code=code) + source[at:]
