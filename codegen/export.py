"""Export a contract controller to C: kernel, C API, README, Makefile fragment, manifest.

Only the contract is used: the step Function and the z, y, r, p layouts, z0() and the
default gains. Any controller in the registry exports the same way. The C, the README
and the Makefile fragment are templates (:func:`symtdc.codegen.capi.text`); the JSON
manifest beside them is written from the same layouts (:func:`manifest`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from symtdc.codegen import capi, flags
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.kernel import KernelSource, generate_kernel, kernel_function
from symtdc.codegen.options import ExportOptions, c_identifier
from symtdc.controllers.base import Controller
from symtdc.layout import Field, Layout


@dataclass(frozen=True)
class Export:
    """An exported controller: where its files are and what they contain.

    Attributes
    ----------
    controller
        The controller that was exported.
    options
        How.
    directory
        Folder of the files.
    spec
        What the C API was generated from.
    kernel
        The generated kernel.
    files
        Paths by role: ``header``, ``source``, ``kernel_header``, ``kernel_source``,
        ``makefile``, ``readme``, ``manifest``.
    manifest
        The JSON manifest as a dictionary.
    """

    controller: Controller
    options: ExportOptions
    directory: Path
    spec: capi.ApiSpec
    kernel: KernelSource
    files: dict[str, Path]
    manifest: dict[str, Any]

    @property
    def prefix(self) -> str:
        """C prefix of the API."""
        return self.spec.prefix

    @property
    def c_sources(self) -> list[Path]:
        """The two .c files to compile."""
        return [self.files["source"], self.files["kernel_source"]]


def check_contract(controller: Controller) -> None:
    """Check what the generator relies on, before any work.

    Raises
    ------
    CodegenError
        If the step's inputs or outputs are not (z, y, r, p) -> (tau, z_next) with the
        layout sizes, or z0 / p have the wrong length.
    """
    step = controller.step
    name = controller.name
    if list(step.name_in()) != ["z", "y", "r", "p"] or list(step.name_out()) != ["tau", "z_next"]:
        raise CodegenError(
            f"{name}: step must be (z, y, r, p) -> (tau, z_next), got "
            f"({', '.join(step.name_in())}) -> ({', '.join(step.name_out())})"
        )
    sizes = {k: getattr(controller, f"{k}_layout").size for k in ("z", "y", "r", "p")}
    for i, key in enumerate(sizes):
        if step.numel_in(i) != sizes[key] or (step.size2_in(i) > 1 and step.size1_in(i) > 1):
            raise CodegenError(
                f"{name}: input {key} has shape {step.size_in(i)}, its layout {sizes[key]} entries"
            )
    if step.numel_out(0) != controller.n or step.numel_out(1) != sizes["z"]:
        raise CodegenError(
            f"{name}: outputs tau {step.size_out(0)} and z_next {step.size_out(1)} do not match "
            f"n = {controller.n} and the z layout ({sizes['z']})"
        )
    if controller.z0().size != sizes["z"] or controller.p.size != sizes["p"]:
        raise CodegenError(f"{name}: z0() or the default p has the wrong length")


def api_spec(controller: Controller, options: ExportOptions) -> capi.ApiSpec:
    """The C API description of ``controller`` exported with ``options``."""
    prefix = options.prefix or c_identifier(controller.name)
    tau = Layout((Field("tau", controller.n, description="joint torque to apply (N m)"),))
    return capi.ApiSpec(
        prefix=prefix,
        controller=controller.name,
        real=options.real,
        layouts={**{k: getattr(controller, f"{k}_layout") for k in "zpyr"}, "tau": tau},
        z0=controller.z0(),
        p_default=controller.p,
        baked=options.bake_gains,
        kernel=f"{prefix}_kernel",
        n=controller.n,
        h=controller.h,
        measurement=str(controller.describe().get("options", {}).get("measurement", "ideal")),
    )


def c_sources(
    controller: Controller, options: ExportOptions
) -> tuple[capi.ApiSpec, KernelSource, dict[str, str]]:
    """The C API description, the kernel and the four C files (name -> text) of
    ``controller``, once :func:`check_contract` has passed (no files written)."""
    check_contract(controller)
    spec = api_spec(controller, options)
    fixed = {"p": controller.p} if options.bake_gains else None
    fn = kernel_function(controller.step, spec.kernel, fixed)
    kernel = generate_kernel(fn, options.real, options.math)
    spec = dataclasses.replace(spec, work_iw=kernel.sizes.iw, work_w=kernel.sizes.w)
    texts = {
        f"{spec.prefix}.h": capi.text("api.h.j2", spec),
        f"{spec.prefix}.c": capi.text("api.c.j2", spec),
        f"{kernel.name}.h": kernel.header,
        f"{kernel.name}.c": kernel.source,
    }
    return spec, kernel, texts


def manifest(spec: capi.ApiSpec, kernel: KernelSource, describe: dict[str, Any]) -> dict[str, Any]:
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
        "casadi_ops": dataclasses.asdict(kernel.ops),
        "math_functions": sorted(kernel.math_functions),
        "portable_math": sorted(kernel.portable),
        "layouts": {role: lay(role) for role in ("z", "p", "y", "r", "tau")},
        "z0": [float(x) for x in spec.z0],
        "p": [float(x) for x in spec.p_default],
        "error_codes": {k: c for k, (c, _) in capi.ERROR_CODES.items()},
        "cflags": flags.c_flags(spec.real == "float"),
        "versions": {"symtdc": __version__, "casadi": ca.__version__},
    }


def export_controller(
    controller: Controller,
    out: Path | str,
    options: ExportOptions | None = None,
    gains_file: dict[str, str] | None = None,
    release: dict[str, Any] | None = None,
) -> Export:
    """Write the C of ``controller`` into folder ``out``.

    Parameters
    ----------
    controller
        Any controller obeying the contract.
    out
        Output folder (created).
    options
        Real type, baked gains, math, prefix.
    gains_file
        Where the controller's gains came from (``file`` and its ``sha256``), recorded
        in the manifest beside the gains.
    release
        The release gate's verdict (``certified``, ``allow_uncertified``, ``gate``:
        :meth:`symtdc.codegen.gate.GateReport.as_dict`), recorded in the manifest as
        ``release``; an uncertified export also says so at the top of its README.

    Returns
    -------
    Export
        Paths and contents.

    Raises
    ------
    CodegenError
        If the controller breaks the contract, or cannot be made into C as asked.
    """
    options = options or ExportOptions()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CodegenError(f"--out: {str(out)!r} exists and is not a folder")
    spec, kernel, c_texts = c_sources(controller, options)
    meta = manifest(spec, kernel, controller.describe())
    meta["gains"] = {
        "values": controller.gains.as_dict(),
        "units": controller.gains.units(),
        "baked": options.bake_gains,
        **({"file": gains_file["file"], "sha256": gains_file["sha256"]} if gains_file else {}),
    }
    meta["options"] = {
        "real": options.real,
        "bake_gains": options.bake_gains,
        "math": options.math if options.is_float else "libm",
    }
    if release is not None:
        meta["release"] = release
    failures = None
    if release is not None and not release.get("certified", False):
        failures = list(release.get("gate", {}).get("failures", []))
    roles = ("header", "source", "kernel_header", "kernel_source")
    texts = {
        **dict(zip(roles, c_texts.items(), strict=True)),
        "makefile": (f"{spec.prefix}.mk", capi.text("api.mk.j2", spec)),
        "readme": ("README.md", capi.text("README.md.j2", spec, kernel=kernel, failures=failures)),
        "manifest": (f"{spec.prefix}.json", json.dumps(meta, indent=2) + "\n"),
    }
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for role, (fname, text) in texts.items():
        path = out / fname
        path.write_text(text)
        files[role] = path
    return Export(controller, options, out, spec, kernel, files, meta)
