"""Build an export for the host with gcc and call it through ctypes.

CasADi's ``external`` is not used: it crashes on code generated with
``casadi_int=int``, and it would bypass our C API, which is what is under test.
The library is built with the same strict flags and ``-ffp-contract=off`` as the MCU
build, so a float host build rounds exactly as the Cortex-M4F does.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.codegen import flags
from symtdc.codegen.capi import ERROR_CODES
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.export import Export
from symtdc.codegen.toolchain import host_gcc, run


def build_shared(
    sources: list[Path],
    out: Path,
    is_float: bool,
    include: list[Path] | None = None,
    opt: tuple[str, ...] = flags.OPT,
    shared: bool = True,
    what: str = "host gcc",
) -> Path:
    """Compile C ``sources`` into the shared library ``out`` with the strict flags (into a
    program with ``shared=False``; ``what`` names the step in a build error)."""
    gcc = host_gcc()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    incs = [f"-I{p}" for p in (include or sorted({s.parent for s in sources}))]
    cmd = [gcc, *flags.c_flags(is_float, opt=opt), *(["-fPIC", "-shared"] if shared else []), *incs]
    cmd += [str(s) for s in sources] + ["-o", str(out), "-lm"]
    run(cmd, what)
    return out


@dataclass(frozen=True)
class StepResult:
    """One call of the C step: its return code, and what it left in out and the state."""

    code: int
    tau: np.ndarray
    z: np.ndarray

    @property
    def ok(self) -> bool:
        """True when the step returned OK."""
        return self.code == 0


class HostController:
    """An export compiled for the host, called through its C API.

    Parameters
    ----------
    export
        The export to build.
    build_dir
        Where the shared library goes (the export folder by default).
    """

    def __init__(self, export: Export, build_dir: Path | None = None) -> None:
        self.export = export
        self.spec = export.spec
        self.dtype = np.float32 if export.options.is_float else np.float64
        self._ct = ctypes.c_float if export.options.is_float else ctypes.c_double
        lib_path = Path(build_dir or export.directory) / f"lib{self.spec.prefix}.so"
        build_shared(export.c_sources, lib_path, export.options.is_float)
        self._lib = ctypes.CDLL(str(lib_path))
        P = self.spec.prefix
        ptr = ctypes.POINTER(self._ct)
        self._init = getattr(self._lib, f"{P}_init")
        self._init.argtypes, self._init.restype = [ptr], None
        self._params_default = getattr(self._lib, f"{P}_params_default")
        self._params_default.argtypes, self._params_default.restype = [ptr], None
        self._step = getattr(self._lib, f"{P}_step")
        self._step.argtypes = [ptr, ptr, ptr, ptr, ptr]
        self._step.restype = ctypes.c_int
        lay = self.spec.layouts
        self.sizes = {k: lay[k].size for k in ("z", "p", "y", "r", "tau")}

    def _buf(self, role: str, values: np.ndarray | None = None, copies: int = 1) -> ctypes.Array:
        """max(size, 1) reals of ``role`` (``copies`` times), the first filled from ``values``.

        A ``P_state`` is the z buffer with ``copies=2``: z, then the scratch z_next.
        """
        buf = (self._ct * (copies * max(self.sizes[role], 1)))()
        if values is not None:
            arr = np.asarray(values, dtype=float).ravel()
            if arr.size != self.sizes[role]:
                raise CodegenError(f"{role}: expected {self.sizes[role]} values, got {arr.size}")
            buf[: arr.size] = arr.astype(self.dtype).tolist()
        return buf

    def _array(self, buf: ctypes.Array, role: str) -> np.ndarray:
        return np.array(buf[: self.sizes[role]], dtype=self.dtype)

    def _written(self, fn: Any, role: str, copies: int = 1) -> np.ndarray:
        """What the C function ``fn`` writes into a fresh ``role`` buffer."""
        buf = self._buf(role, copies=copies)
        fn(buf)
        return self._array(buf, role)

    def init(self) -> np.ndarray:
        """z0 as the C init function writes it (into a ``P_state``: z, then z_next)."""
        return self._written(self._init, "z", copies=2)

    def params_default(self) -> np.ndarray:
        """The default gains as the C API writes them."""
        return self._written(self._params_default, "p")

    def step(
        self,
        z: np.ndarray,
        y: np.ndarray,
        r: np.ndarray,
        p: np.ndarray | None = None,
        tau_before: np.ndarray | None = None,
        p_null: bool = False,
    ) -> StepResult:
        """Call the C step once.

        ``tau_before`` pre-fills ``out`` (to check that an error leaves it alone);
        ``p_null`` passes a NULL params pointer.
        """
        zb, yb, rb = self._buf("z", z, copies=2), self._buf("y", y), self._buf("r", r)
        pb = None if p_null else self._buf("p", self.export.controller.p if p is None else p)
        ob = self._buf("tau", tau_before if tau_before is not None else np.zeros(self.sizes["tau"]))
        code = self._step(zb, pb, yb, rb, ob)
        return StepResult(int(code), self._array(ob, "tau"), self._array(zb, "z"))


ERROR = {name: code for name, (code, _) in ERROR_CODES.items()}
