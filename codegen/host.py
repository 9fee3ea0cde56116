"""Build an export for the host with gcc, call it through ctypes, and prove it: the C
step against the CasADi Function it was generated from.

CasADi's ``external`` is not used: it crashes on code generated with
``casadi_int=int``, and it would bypass our C API, which is what is under test.
The library is built with the same strict flags and ``-ffp-contract=off`` as the MCU
build, so a float host build rounds exactly as the Cortex-M4F does. The proof:

* double: every output within 1e-12 relative (scaled by the output's magnitude, at
  least 1), since the C performs the Function's operations in the same order with the
  same libm;
* float: every output as :func:`codegen.rounding.float_error_bound` predicts, exactly
  the IEEE result where only basic operations are involved, else within twice the
  first-order rounding bound; inputs where float may take another branch are skipped
  (and counted);
* a non-finite entry in any input gives ``ERR_NONFINITE_INPUT`` and leaves out and the
  state as they were; a NULL pointer gives ``ERR_NULL``.

Inputs: random ones (the tests draw them with hypothesis, the command line with a
seeded generator), and a recorded closed-loop trajectory, stepped with the C code's own
memory.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from symtdc.codegen import flags
from symtdc.codegen.capi import API_FUNCTIONS, ERROR_CODES
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.export import Export
from symtdc.codegen.rounding import float_error_bound
from symtdc.codegen.toolchain import host_gcc, run

if TYPE_CHECKING:
    from symtdc.codegen.replay import Recording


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


def bind(lib: Any, prefix: str, pointer: Any) -> tuple[Any, Any, Any]:
    """The C API's ``init``, ``params_default`` and ``step`` in the loaded ``lib``, their
    arguments typed (every real pointer as ``pointer``)."""
    init, default, step = (getattr(lib, f"{prefix}_{f}") for f in API_FUNCTIONS)
    for fn in (init, default):
        fn.argtypes, fn.restype = [pointer], None
    step.argtypes, step.restype = [pointer] * 5, ctypes.c_int
    return init, default, step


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
        ptr = ctypes.POINTER(self._ct)
        self._init, self._params_default, self._step = bind(self._lib, self.spec.prefix, ptr)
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


DOUBLE_RTOL = 1e-12
FLOAT_FACTOR = 2.0
#: range of random memory, measurements and references; gains are scaled by U(0.5, 2)
RANDOM_SCALE = 3.0


@dataclass
class Tally:
    """Counts of a verification run."""

    compared: int = 0
    skipped_uncertain: int = 0
    exact_entries: int = 0
    bounded_entries: int = 0
    worst_ratio: float = 0.0
    worst_relative: float = 0.0
    failures: list[str] = field(default_factory=list)


def compare_once(
    host: HostController,
    z: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    p: np.ndarray,
    tally: Tally | None = None,
) -> list[str]:
    """Call the C step once and compare it with the CasADi Function.

    Returns the list of disagreements (empty when it agrees). With baked gains ``p``
    must be the export's gains.
    """
    tally = tally if tally is not None else Tally()
    export = host.export
    ref = [np.asarray(o, dtype=float).ravel() for o in export.controller.step(z, y, r, p)]
    res = host.step(z, y, r, p)
    if not all(np.isfinite(o).all() for o in ref):
        # the Function overflows or divides by zero here: double C must say so; float
        # C rounds differently near such points, so it is not compared
        if not export.options.is_float and res.code != ERROR["ERR_NONFINITE_OUTPUT"]:
            return [f"non-finite Function output, C returned {res.code}"]
        return []
    got = [res.tau, res.z]
    if export.options.is_float:
        ins = [np.asarray(a, dtype=float).ravel() for a in (z, y, r, p)]  # the kernel's
        bound = float_error_bound(
            export.kernel.function,
            ins[:3] if export.options.bake_gains else ins,
            export.options.math,
        )
        if bound.uncertain:
            tally.skipped_uncertain += 1
            return []
    if res.code != ERROR["OK"]:
        return [f"C returned {res.code} for finite inputs and outputs"]
    if export.options.is_float:
        bad = bound.check(got, FLOAT_FACTOR)
        for g, v, b, ex in zip(got, bound.values, bound.bounds, bound.exact, strict=True):
            tally.exact_entries += int(ex.sum())
            tally.bounded_entries += int((~ex).sum())
            if (~ex).any():
                ratio = np.abs(np.asarray(g, float) - v)[~ex] / np.maximum(b[~ex], 1e-300)
                tally.worst_ratio = max(tally.worst_ratio, float(ratio.max()))
    else:
        bad = []
        for i, (g, v) in enumerate(zip(got, ref, strict=True)):
            scale = max(1.0, float(np.max(np.abs(v)))) if v.size else 1.0
            err = np.abs(g - v)
            tally.worst_relative = max(tally.worst_relative, float(err.max(initial=0.0)) / scale)
            if not np.all(err <= DOUBLE_RTOL * np.maximum(np.abs(v), scale)):
                bad.append(f"output {i}: max |C - Function| {err.max():.3e} beyond 1e-12 relative")
    tally.compared += 1
    tally.failures += bad
    return bad


def random_inputs(export: Export, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """One random (z, y, r, p) in the ranges of :data:`RANDOM_SCALE`."""
    c = export.controller
    z, y, r = (
        rng.uniform(-RANDOM_SCALE, RANDOM_SCALE, n)
        for n in (c.z_layout.size, c.y_layout.size, c.r_layout.size)
    )
    p = c.p if export.options.bake_gains else c.p * rng.uniform(0.5, 2.0, c.p.size)
    return z, y, r, p


def check_nonfinite(host: HostController, z, y, r, p) -> list[str]:  # type: ignore[no-untyped-def]
    """Inject NaN, +Inf and -Inf into each input in turn: error code, nothing written."""
    bad = []
    sentinel = np.full(host.sizes["tau"], 12345.0)
    roles = ["z", "y", "r"] + ([] if host.export.options.bake_gains else ["p"])
    for role in roles:
        if host.sizes[role] == 0:
            continue
        for value in (np.nan, np.inf, -np.inf):
            args = {k: np.array(v, float) for k, v in zip("zyrp", (z, y, r, p), strict=True)}
            args[role][host.sizes[role] // 2] = value
            res = host.step(**args, tau_before=sentinel)
            same_z = np.array_equal(res.z, args["z"].astype(host.dtype), equal_nan=True)
            if (
                res.code != ERROR["ERR_NONFINITE_INPUT"]
                or not same_z
                or not np.array_equal(res.tau, sentinel.astype(host.dtype))
            ):
                bad.append(f"{value} in {role}: code {res.code}, state or out written")
    if not host.export.options.bake_gains:
        res = host.step(z, y, r, p, p_null=True)
        if res.code != ERROR["ERR_NULL"]:
            bad.append(f"NULL params: code {res.code}, expected ERR_NULL")
    return bad


def check_trajectory(host: HostController, rec: Recording, tally: Tally) -> list[str]:
    """Step through a recording with the C code's own memory, comparing every step."""
    export = host.export
    p = export.controller.p
    z = host.init()
    bad: list[str] = []
    for k in range(rec.samples):
        y, r = rec.Y[:, k], rec.R[:, k]
        if export.options.is_float:
            y, r = (np.asarray(a, np.float32).astype(float) for a in (y, r))
        msgs = compare_once(host, z.astype(float), y, r, p, tally)
        bad += [f"step {k}: {m}" for m in msgs]
        z = host.step(z, y, r, p).z
    return bad


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify_host`."""

    controller: str
    tag: str
    random: Tally
    trajectory: Tally
    nonfinite: list[str]

    @property
    def ok(self) -> bool:
        """Nothing disagreed."""
        return not (self.random.failures or self.trajectory.failures or self.nonfinite)

    def lines(self) -> list[str]:
        """Human-readable summary."""
        out = [
            f"verify {self.controller} ({self.tag}) on the host: {'ok' if self.ok else 'FAILED'}"
        ]
        for name, t in (("random inputs", self.random), ("recorded trajectory", self.trajectory)):
            if "double" in self.tag:
                out.append(
                    f"  {name}: {t.compared} steps, worst |C - Function| / scale "
                    f"{t.worst_relative:.2e} (tolerance {DOUBLE_RTOL:g})"
                )
            else:
                out.append(
                    f"  {name}: {t.compared} steps, {t.exact_entries} entries bit-exact to IEEE, "
                    f"{t.bounded_entries} within {t.worst_ratio:.2f} of their rounding bound "
                    f"(tolerance {FLOAT_FACTOR:g}), {t.skipped_uncertain} skipped (branch)"
                )
            out += [f"    {m}" for m in t.failures[:5]]
        nonfinite = "; ".join(self.nonfinite[:3]) or "error codes, nothing written"
        out.append(f"  non-finite inputs and NULL: {nonfinite}")
        return out


def verify_host(
    export: Export,
    recording: Recording | None = None,
    random_samples: int = 200,
    seed: int = 0,
    build_dir: Path | None = None,
) -> VerifyReport:
    """Build ``export`` for the host and run the whole host proof (module docstring)."""
    host = HostController(export, build_dir)
    rng = np.random.default_rng(seed)
    rand = Tally()
    for _ in range(random_samples):
        compare_once(host, *random_inputs(export, rng), tally=rand)
    traj = Tally()
    if recording is not None:
        check_trajectory(host, recording, traj)
    nonfinite = check_nonfinite(host, *random_inputs(export, rng))
    return VerifyReport(export.controller.name, export.options.tag(), rand, traj, nonfinite)
