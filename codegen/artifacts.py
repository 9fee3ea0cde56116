"""The files beside the C code: a README for firmware authors, a Makefile fragment and
a JSON manifest, all written from the same layouts as the C API."""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca

from symtdc.codegen import capi, flags
from symtdc.codegen.capi import ERROR_CODES, ApiSpec
from symtdc.codegen.kernel import KernelSource
from symtdc.controllers.base import SENSOR_SIGNALS
from symtdc.templates import render


def _context(spec: ApiSpec) -> dict[str, Any]:
    return {
        **capi.context(spec),
        "c_flags": " ".join(flags.c_flags(spec.real == "float")),
        "m4f_flags": " ".join(flags.CORTEX_M4F),
    }


def makefile(spec: ApiSpec) -> str:
    """Text of ``<prefix>.mk``: sources, include path and flags for a firmware Makefile."""
    return render(capi.PACKAGE, "api.mk.j2", **_context(spec))


def readme(spec: ApiSpec, kernel: KernelSource, failures: list[str] | None = None) -> str:
    """Text of ``README.md`` for the people who put the files into firmware.

    ``failures``: the release gate's, when the export is uncertified (said at the top).
    """
    return render(
        capi.PACKAGE,
        "README.md.j2",
        **_context(spec),
        kernel=kernel,
        sensors=SENSOR_SIGNALS,
        failures=failures,
    )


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
