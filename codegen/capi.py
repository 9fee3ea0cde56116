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
from typing import Any

import numpy as np

from symtdc.codegen import flags
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.options import field_identifiers
from symtdc.controllers.base import SENSOR_SIGNALS
from symtdc.layout import Layout
from symtdc.toolchain import render

#: the package whose ``templates/`` folder holds the generated files' templates
PACKAGE = "symtdc.codegen"

#: the functions of the C API (after the prefix ``P_``)
API_FUNCTIONS: tuple[str, ...] = ("init", "params_default", "step")
#: return codes of the step, in order
ERROR_CODES: dict[str, tuple[int, str]] = {
    "OK": (0, "success: out and the state hold the new values"),
    "ERR_NULL": (1, "a required pointer is NULL; nothing written"),
    "ERR_NONFINITE_INPUT": (2, "state, params, meas or ref holds NaN or Inf; nothing written"),
    "ERR_NONFINITE_OUTPUT": (3, "tau or the next state would be NaN or Inf; nothing written"),
    "ERR_KERNEL": (4, "the CasADi kernel reported failure; nothing written"),
}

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


def literals(values: object, real: str) -> list[str]:
    """Exact C literals of ``values``; one zero for none (C has no empty arrays)."""
    vals = [c_number(v, real) for v in np.asarray(values, dtype=float).ravel()]
    return vals or [c_number(0.0, real)]


def _struct(spec: ApiSpec, suffix: str, role: str, what: str) -> dict[str, Any]:
    """One struct of the API: (field, C member name, array dimensions) per layout field."""
    lay = spec.layouts[role]
    idents = field_identifiers(lay.names, f"{role} layout") if lay.size else ()
    if len({i.upper() for i in idents}) != len(idents):  # the offset macros' names
        raise CodegenError(f"{role} layout: field names {list(lay.names)} collide in upper case")
    dims = [
        "" if f.size == 1 else f"[{f.rows}]" if f.cols == 1 else f"[{f.cols}][{f.rows}]"
        for f in lay.fields
    ]
    members = list(zip(lay.fields, idents, dims, strict=True))
    return {"suffix": suffix, "role": role, "what": what, "layout": lay, "members": members}


def context(spec: ApiSpec) -> dict[str, Any]:
    """What the templates of the export are rendered from (:func:`text`)."""
    return {
        "spec": spec,
        "P": spec.prefix,
        "U": spec.upper,
        "K": spec.kernel,
        "h_literal": c_number(spec.h, spec.real),
        "h_text": f"{spec.h:g}",
        "measurement_note": MEASUREMENT_NOTES[spec.measurement],
        "errors": [(k, c, doc) for k, (c, doc) in ERROR_CODES.items()],
        "structs": [_struct(spec, *s) for s in STRUCTS],
        "z0": literals(spec.z0, spec.real) if np.any(spec.z0) else None,
        "p_default": literals(spec.p_default, spec.real),
        "c_flags": " ".join(flags.c_flags(spec.real == "float")),
        "m4f_flags": " ".join(flags.CORTEX_M4F),
        "sensors": SENSOR_SIGNALS,
    }


#: what the measurement struct holds, by measurement model (header and README)
MEASUREMENT_NOTES: dict[str, str] = {
    "ideal": "Measurement 'ideal': meas holds every signal the law reads from sensors.",
    "difference": "Measurement 'difference': meas holds the positions q only (encoders); "
    "the\n * velocity and delayed acceleration are differences of q kept in the state "
    "(q_hist).",
}


def text(template: str, spec: ApiSpec, **extra: Any) -> str:
    """A file of the export: ``template`` (``api.h.j2`` for ``<prefix>.h``, ``api.c.j2``,
    ``api.mk.j2``, ``README.md.j2``) rendered from :func:`context` and ``extra``."""
    return render(PACKAGE, template, **context(spec), **extra)
