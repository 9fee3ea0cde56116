"""The JSON manifest beside the C code, written from the same layouts as the C API (the
README and the Makefile fragment are templates: :func:`symtdc.codegen.capi.text`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca

from symtdc.codegen import flags
from symtdc.codegen.capi import ERROR_CODES, ApiSpec
from symtdc.codegen.kernel import KernelSource


def manifest(spec: ApiSpec, kernel: KernelSource, describe: dict[str, Any]) -> dict[str, Any]:
    """Plain-JSON description of an export."""
    from symtdc import __version__

    def lay(role: str) -> list[dict[str, Any]]:
        layout = spec.layouts[role]
        return [
            {
                "name": f.name,
                "rows": f.rows,
                "cols": f.cols,
                "offset": layout.slice(f.name).start,
                "description": f.description,
            }
            for f in layout.fields
        ]

    return {
        "prefix": spec.prefix,
        "controller": describe,
        "real": spec.real,
        "measurement": spec.measurement,
        "baked_gains": spec.baked,
        "kernel": kernel.name,
        "work": dataclasses.asdict(kernel.sizes),
        "casadi_ops": {
            "instructions": kernel.ops.instructions,
            "arithmetic": kernel.ops.arithmetic,
            "by_op": kernel.ops.by_op,
        },
        "math_functions": sorted(kernel.math_functions),
        "portable_math": sorted(kernel.portable),
        "layouts": {role: lay(role) for role in ("z", "p", "y", "r", "tau")},
        "z0": [float(x) for x in spec.z0],
        "p": [float(x) for x in spec.p_default],
        "error_codes": {k: c for k, (c, _) in ERROR_CODES.items()},
        "cflags": flags.c_flags(spec.real == "float"),
        "versions": {"symtdc": __version__, "casadi": ca.__version__},
    }
