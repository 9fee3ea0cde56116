"""Our C API around a kernel: named structs, init, and a checked step.

For prefix ``P`` the header declares, from the controller's layouts:

* ``P_z`` (the memory z), ``P_params`` (p), ``P_meas`` (y), ``P_ref`` (r), ``P_out``
  (tau): each a union of a flat array ``flat[...]`` and a struct ``named`` with one
  member per layout field (a scalar, a vector ``x[rows]``, or a matrix
  ``x[cols][rows]``, column by column, as the layout stores it);
* ``P_state``: the memory ``z`` and a scratch array ``z_next`` of the same size, where
  the step puts the next memory until it has been checked (held here rather than on
  the stack, which in an interrupt handler is the scarcer resource);
* ``P_init(P_state*)``: the initial memory z0;
* ``P_params_default(P_params*)``: the controller's gains;
* ``int P_step(P_state*, const P_params*, const P_meas*, const P_ref*, P_out*)``.

The step checks every input for NaN and infinity, runs the kernel into local buffers,
checks its outputs, and only then writes ``out`` and the state: on any error code
neither is touched. No malloc, no printf, no mutable static data; CasADi's work arrays
are locals sized at generation time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symtdc.codegen.cnames import field_identifiers
from symtdc.codegen.errors import CodegenError
from symtdc.layout import Field, Layout

#: return codes of the step, in order
ERROR_CODES: dict[str, tuple[int, str]] = {
    "OK": (0, "success: out and the state hold the new values"),
    "ERR_NULL": (1, "a required pointer is NULL; nothing written"),
    "ERR_NONFINITE_INPUT": (2, "state, params, meas or ref holds NaN or Inf; nothing written"),
    "ERR_NONFINITE_OUTPUT": (3, "tau or the next state would be NaN or Inf; nothing written"),
    "ERR_KERNEL": (4, "the CasADi kernel reported failure; nothing written"),
}

#: GCC and clang unroll the loop that follows; other compilers ignore it
UNROLL = "#pragma GCC unroll 64"

#: (C type suffix, layout role, what it holds)
STRUCTS: tuple[tuple[str, str, str], ...] = (
    ("z", "z", "controller memory z"),
    ("params", "p", "gains p"),
    ("meas", "y", "measurements y"),
    ("ref", "r", "reference r"),
    ("out", "tau", "output torque tau"),
)


@dataclass(frozen=True)
class ApiSpec:
    """Everything the C API is generated from.

    Attributes
    ----------
    prefix
        C prefix of every name.
    controller
        Registry name of the controller, for comments.
    real
        ``"double"`` or ``"float"``.
    layouts
        Layouts by role: ``z``, ``p``, ``y``, ``r``, ``tau``.
    z0, p_default
        Initial memory and default gains.
    baked
        Gains baked into the kernel.
    kernel
        Name of the CasADi kernel function.
    n, h
        Joints and sample time.
    work_iw, work_w
        Sizes of the kernel's integer and real work arrays (locals of the step; none
        are declared when zero).
    measurement
        ``"ideal"`` or ``"difference"`` (what ``P_meas`` holds), for comments.
    """

    prefix: str
    controller: str
    real: str
    layouts: dict[str, Layout]
    z0: np.ndarray
    p_default: np.ndarray
    baked: bool
    kernel: str
    n: int
    h: float
    work_iw: int = 0
    work_w: int = 0
    measurement: str = "ideal"

    @property
    def upper(self) -> str:
        """Prefix for macros."""
        return self.prefix.upper()


def c_number(x: float, real: str) -> str:
    """A C literal of ``x`` that reads back exactly (hexadecimal for exactness)."""
    if real == "float":
        x = float(np.float32(x))
    if not np.isfinite(x):
        raise CodegenError(f"cannot write the non-finite value {x} as a C constant")
    text = float(x).hex()
    return text + ("f" if real == "float" else "")


def _member(f: Field, ident: str, real_t: str) -> str:
    if f.size == 1:
        decl = f"{real_t} {ident};"
    elif f.cols == 1:
        decl = f"{real_t} {ident}[{f.rows}];"
    else:
        decl = f"{real_t} {ident}[{f.cols}][{f.rows}];"
    note = f.description.replace("*/", "* /")
    shape = "" if f.cols == 1 else f" ({f.rows}x{f.cols}, column k is {ident}[k])"
    return f"  {decl:<34} /* {note}{shape} */"


def _struct(spec: ApiSpec, suffix: str, role: str, what: str) -> str:
    lay = spec.layouts[role]
    P, real_t = spec.prefix, f"{spec.prefix}_real"
    size_macro = f"{spec.upper}_N{role.upper()}"
    lines = [f"/* {what} */", "typedef struct {"]
    if lay.size == 0:
        lines.append(f"  {real_t} unused_;                   /* {what} is empty */")
    else:
        idents = field_identifiers(lay.names, f"{role} layout")
        lines += [_member(f, i, real_t) for f, i in zip(lay.fields, idents, strict=True)]
    lines.append(f"}} {P}_{suffix}_fields;")
    flat = size_macro if lay.size else "1"
    lines.append(
        f"typedef union {{ {real_t} flat[{flat}]; {P}_{suffix}_fields named; }} {P}_{suffix};"
    )
    return "\n".join(lines)


def _offsets(spec: ApiSpec, role: str) -> list[str]:
    lay = spec.layouts[role]
    if not lay.size:
        return []
    idents = field_identifiers(lay.names, f"{role} layout")
    upper = [i.upper() for i in idents]
    if len(set(upper)) != len(upper):
        raise CodegenError(f"{role} layout: field names {list(lay.names)} collide in upper case")
    out = []
    for f, u in zip(lay.fields, upper, strict=True):
        sl = lay.slice(f.name)
        out.append(f"#define {spec.upper}_{role.upper()}_{u} {sl.start}  /* size {f.size} */")
    return out


#: what the measurement struct holds, by measurement model (header and README)
MEASUREMENT_NOTES: dict[str, str] = {
    "ideal": "Measurement 'ideal': meas holds every signal the law reads from sensors.",
    "difference": "Measurement 'difference': meas holds the positions q only (encoders); "
    "the\n * velocity and delayed acceleration are differences of q kept in the state "
    "(q_hist).",
}


def header(spec: ApiSpec) -> str:
    """Text of ``<prefix>.h``."""
    P, U = spec.prefix, spec.upper
    sizes = {role: spec.layouts[role].size for role in ("z", "p", "y", "r", "tau")}
    lines = [
        f"/* {P}.h: C API of the symtdc controller '{spec.controller}' ({spec.real}, gains "
        f"{'baked' if spec.baked else 'at run time'}).",
        " * Generated by symtdc's codegen; see README.md beside this file. C99.",
        f" * {MEASUREMENT_NOTES[spec.measurement]} */",
        f"#ifndef {U}_H",
        f"#define {U}_H",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"typedef {spec.real} {P}_real;",
        "",
        f"#define {U}_N_JOINTS {spec.n}",
        f"#define {U}_SAMPLE_TIME {c_number(spec.h, spec.real)}  /* h (s) = {spec.h:g} */",
        f"#define {U}_NZ {sizes['z']}",
        f"#define {U}_NP {sizes['p']}",
        f"#define {U}_NY {sizes['y']}",
        f"#define {U}_NR {sizes['r']}",
        f"#define {U}_NTAU {sizes['tau']}",
        f"#define {U}_GAINS_BAKED {int(spec.baked)}",
        f"#define {U}_REAL_IS_FLOAT {int(spec.real == 'float')}",
        "",
        "/* return codes of the step */",
    ]
    lines += [f"#define {U}_{k} {c}  /* {doc} */" for k, (c, doc) in ERROR_CODES.items()]
    for role in ("z", "p", "y", "r"):
        off = _offsets(spec, role)
        if off:
            lines += ["", f"/* offsets of the {role} fields in .flat */", *off]
    for suffix, role, what in STRUCTS:
        lines += ["", _struct(spec, suffix, role, what)]
    baked_note = " (ignored: the gains are baked in; may be NULL)" if spec.baked else ""
    lines += [
        "",
        "/* the controller's state: its memory z, and scratch for the next z */",
        "typedef struct {",
        f"  {P}_z z;",
        f"  {P}_real z_next[{U}_NZ > 0 ? {U}_NZ : 1];",
        f"}} {P}_state;",
        "",
        "/* Set the memory to its initial value z0. */",
        f"void {P}_init({P}_state* state);",
        "",
        "/* Fill params with the gains the controller was exported with. */",
        f"void {P}_params_default({P}_params* params);",
        "",
        f"/* One sample: tau from (state, params{baked_note}, meas, ref), then the",
        f" * next state. Returns {U}_OK, or an error code and writes nothing. */",
        f"int {P}_step({P}_state* state, const {P}_params* params, const {P}_meas* meas,",
        f"    const {P}_ref* ref, {P}_out* out);",
        "",
        "#ifdef __cplusplus",
        '} /* extern "C" */',
        "#endif",
        "",
        f"#endif /* {U}_H */",
        "",
    ]
    return "\n".join(lines)


def _table(name: str, values: np.ndarray, real: str, P: str) -> str:
    vals = [c_number(v, real) for v in np.asarray(values, dtype=float).ravel()] or [
        c_number(0.0, real)
    ]
    body = ",\n  ".join(", ".join(vals[i : i + 4]) for i in range(0, len(vals), 4))
    return f"static const {P}_real {name}[{len(vals)}] = {{\n  {body}\n}};"


def source(spec: ApiSpec) -> str:
    """Text of ``<prefix>.c``."""
    P, U, K = spec.prefix, spec.upper, spec.kernel
    lay = spec.layouts
    checks = []
    for suffix, role, _ in STRUCTS:
        if lay[role].size:
            checks.append(
                f"typedef char {P}_{suffix}_is_packed[(sizeof({P}_{suffix}_fields) == "
                f"{U}_N{role.upper()} * sizeof({P}_real)) ? 1 : -1];"
            )
    arg_lines = [
        "  arg[0] = state->z.flat;",
        "  arg[1] = meas->flat;",
        "  arg[2] = ref->flat;",
    ]
    if not spec.baked:
        arg_lines.append("  arg[3] = params->flat;")
    finite = [
        f"  if (!{P}_finite(state->z.flat, {U}_NZ) || !{P}_finite(meas->flat, {U}_NY) ||",
        f"      !{P}_finite(ref->flat, {U}_NR)"
        + ("" if spec.baked else f" || !{P}_finite(params->flat, {U}_NP)")
        + ") {",
        f"    return {U}_ERR_NONFINITE_INPUT;",
        "  }",
    ]
    z0_entry = f"{P}_z0[i]" if np.any(spec.z0) else "0"
    work_decl, iw, w = [], "0", "0"
    if spec.work_iw:
        work_decl.append(f"  int iw[{K}_SZ_IW];")
        iw = "iw"
    if spec.work_w:
        work_decl.append(f"  {P}_real w[{K}_SZ_W];")
        w = "w"
    null_check = "!state || !meas || !ref || !out" + ("" if spec.baked else " || !params")
    lines = [
        f"/* {P}.c: C API of the symtdc controller '{spec.controller}'. Generated; C99. */",
        f'#include "{P}.h"',
        f'#include "{K}.h"',
        "",
        "/* the named structs have exactly the layout of the flat arrays */",
        *checks,
        "",
        *([] if not np.any(spec.z0) else [_table(f"{P}_z0", spec.z0, spec.real, P)]),
        _table(f"{P}_p_default", spec.p_default, spec.real, P),
        "",
        "/* 1 if every entry is finite: x - x is +0 for finite x and NaN for NaN or Inf,",
        " * and a sum of +0 stays +0 (do not build with -ffast-math). The sizes are",
        " * constants, so the loops unroll: no loop overhead per entry. */",
        f"static inline int {P}_finite(const {P}_real* x, int n) {{",
        f"  {P}_real acc = 0;",
        "  int i;",
        UNROLL,
        "  for (i = 0; i < n; ++i) acc += x[i] - x[i];",
        "  return acc == 0;",
        "}",
        "",
        f"void {P}_init({P}_state* state) {{",
        "  int i;",
        "  if (!state) return;",
        f"  for (i = 0; i < {U}_NZ; ++i) state->z.flat[i] = {z0_entry};",
        "}",
        "",
        f"void {P}_params_default({P}_params* params) {{",
        "  int i;",
        "  if (!params) return;",
        f"  for (i = 0; i < {U}_NP; ++i) params->flat[i] = {P}_p_default[i];",
        "}",
        "",
        f"int {P}_step({P}_state* state, const {P}_params* params, const {P}_meas* meas,",
        f"    const {P}_ref* ref, {P}_out* out) {{",
        f"  const {P}_real* arg[{K}_SZ_ARG];",
        f"  {P}_real* res[{K}_SZ_RES];",
        *work_decl,
        f"  {P}_real tau[{U}_NTAU];",
        "  int i;",
    ]
    if spec.baked:
        lines.append("  (void)params;")
    lines += [
        f"  if ({null_check}) return {U}_ERR_NULL;",
        *finite,
        *arg_lines,
        "  res[0] = tau;",
        "  res[1] = state->z_next;",
        f"  if ({K}(arg, res, {iw}, {w}, 0) != 0) return {U}_ERR_KERNEL;",
        f"  if (!{P}_finite(tau, {U}_NTAU) || !{P}_finite(state->z_next, {U}_NZ)) {{",
        f"    return {U}_ERR_NONFINITE_OUTPUT;",
        "  }",
        UNROLL,
        f"  for (i = 0; i < {U}_NTAU; ++i) out->flat[i] = tau[i];",
        UNROLL,
        f"  for (i = 0; i < {U}_NZ; ++i) state->z.flat[i] = state->z_next[i];",
        f"  return {U}_OK;",
        "}",
        "",
    ]
    return "\n".join(lines)
