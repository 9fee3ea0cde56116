"""The cross toolchain and QEMU, and running them with errors that say what to install.

Programs are found by the one lookup of the project, :func:`symtdc.toolchain.find_tool`
(re-exported here). A firmware runs on QEMU's mps2-an386 (Cortex-M4F) and its
semihosting output is collected; with ``icount_shift`` set, QEMU advances virtual time
by 2**shift ns per instruction, deterministically; SysTick, clocked at the board's
25 MHz, then counts instructions (codegen/replay.py turns ticks into instructions with
a calibration).

Builds for the Cortex-M4F with arm-none-eabi-gcc: controller objects and firmware for
QEMU's mps2-an386 board (our own startup code and linker script, package data). The
controller's footprint is measured on its own object: the API and kernel objects
partially linked (``ld -r``) with ``--gc-sections`` from the API's three functions, so
that CasADi's unused helpers (``_n_in``, ``_name_in`` ...) do not count, as they would
not in a firmware linked with ``--gc-sections``.
"""

from __future__ import annotations

import functools
import re
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from symtdc.codegen import flags
from symtdc.codegen.capi import API_FUNCTIONS
from symtdc.codegen.ctext import MATH_FUNCTIONS
from symtdc.codegen.errors import BuildError, TargetRunError, ToolchainNotFoundError
from symtdc.codegen.export import Export
from symtdc.toolchain import find_tool

__all__ = ["ArmToolchain", "find_tool", "host_gcc", "qemu_arm", "run", "run_firmware", "run_host"]

BOARD = "mps2-an386"


def run(cmd: Sequence[str], what: str, cwd: Path | None = None, timeout: float = 300) -> str:
    """Run a tool and return its stdout.

    Raises
    ------
    BuildError
        In one line: the step, the file it was making (its ``-o``) or reading, the
        first diagnostic, and where the whole output was saved (``<output>.log``).
    """
    args = list(cmd)  # the file it makes (its -o), else its last argument
    target = args[args.index("-o") + 1] if "-o" in args[:-1] else (args[-1] if args else "?")
    try:
        proc = subprocess.run(
            list(cmd), cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        raise BuildError(f"{what}: timed out after {timeout:g} s making {target}") from None
    if proc.returncode != 0:
        text = f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}"
        raise BuildError(
            f"{what} failed (exit {proc.returncode}) making {target}: "
            f"{first_diagnostic(proc.stdout + proc.stderr)}{save_log(target, text)}"
        )
    return proc.stdout


def run_firmware(elf: Path, icount_shift: int | None = None, timeout: float = 300) -> str:
    """Run ``elf`` on QEMU's mps2-an386 to its exit and return what it printed (module
    docstring).

    Raises
    ------
    TargetRunError
        If QEMU fails, times out, or the program exits non-zero or without ``END``.
    """
    cmd = [qemu_arm(), "-M", BOARD, "-nographic", "-monitor", "none", "-serial", "none"]
    cmd += ["-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    if icount_shift is not None:
        cmd += ["-icount", f"shift={icount_shift}"]
    return run_host(elf, timeout, cmd, f" on QEMU {BOARD}")


def run_host(exe: Path, timeout: float = 300, cmd: list[str] | None = None, where: str = "") -> str:
    """Run a host build of the same program (or ``cmd``, which runs ``exe`` ``where``)
    and return what it printed; errors as :func:`run_firmware`'s."""
    try:
        proc = subprocess.run(
            cmd or [str(exe)], capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        raise TargetRunError(f"running {exe}{where}: timed out after {timeout:g} s") from None
    if proc.returncode != 0 or "END" not in proc.stdout:
        out = proc.stdout + proc.stderr
        raise TargetRunError(
            f"running {exe}{where}: exit {proc.returncode}, "
            f"{first_diagnostic(out[-2000:])}{save_log(exe, out)}"
        )
    return proc.stdout


def first_diagnostic(text: str) -> str:
    """The first line that reads like an error, else the first non-empty line."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in lines:
        if "error" in ln.lower() or "fatal" in ln.lower():
            return ln
    return lines[0] if lines else "(no output)"


def save_log(target: str | Path, text: str) -> str:
    """Write ``text`` to ``<target>.log`` and return ``"; full output in <log>"``."""
    log = Path(f"{target}.log")
    try:
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text(text)
    except OSError:
        return ""
    return f"; full output in {log}"


@dataclass(frozen=True)
class ArmToolchain:
    """arm-none-eabi-gcc with its binutils and newlib (with semihosting, librdimon)."""

    gcc: str
    size: str
    nm: str
    ld: str

    @classmethod
    def find(cls, need_newlib: bool = True) -> ArmToolchain:
        """Locate the toolchain.

        Raises
        ------
        ToolchainNotFoundError
            If a program, or newlib's semihosting library, is missing.
        """
        tc = cls(
            find_tool("arm-none-eabi-gcc"),
            find_tool("arm-none-eabi-size"),
            find_tool("arm-none-eabi-nm"),
            find_tool("arm-none-eabi-ld"),
        )
        if need_newlib:
            out = run(
                [tc.gcc, *flags.CORTEX_M4F, "-print-file-name=librdimon.a"], "arm-none-eabi-gcc"
            ).strip()
            if not Path(out).is_file():
                raise ToolchainNotFoundError(
                    "newlib for arm-none-eabi (librdimon.a, semihosting) not found; install "
                    "the Debian package libnewlib-arm-none-eabi "
                    "(apt-get install libnewlib-arm-none-eabi)"
                )
        return tc


#: ``host_gcc()``: path of the host gcc (Debian package gcc)
host_gcc = functools.partial(find_tool, "gcc")
#: ``qemu_arm()``: path of qemu-system-arm (Debian package qemu-system-arm)
qemu_arm = functools.partial(find_tool, "qemu-system-arm")


#: undefined symbols that mean double precision on a single-precision FPU
_DOUBLE_HELPER = re.compile(r"^__aeabi_(d|cd)\w*$|^__aeabi_\w*2d$|^__(add|sub|mul|div)df3$")
_SIZE_GROUPS = (".text", ".rodata", ".data", ".bss")


def template(name: str) -> Path:
    """Path of a C template shipped with the package (``codegen/c/NAME``)."""
    path = Path(str(resources.files("symtdc.codegen").joinpath("c", name)))
    if not path.is_file():
        raise BuildError(f"package data {name!r} is missing from codegen/c (broken install?)")
    return path


@dataclass(frozen=True)
class ControllerObject:
    """The controller code alone, compiled and measured.

    Attributes
    ----------
    path
        The partially linked object (API + kernel, unused sections dropped).
    sections
        Bytes of .text, .rodata, .data and .bss (every section of that family summed).
    undefined
        Symbols it needs from elsewhere (libm, libgcc, memcpy).
    stack
        Worst-case stack of the step: its frame plus the deepest chain of frames of
        the functions it calls within the object (calls into libm are listed in
        ``external_calls`` and not counted).
    external_calls
        Functions outside the object on the step's call graph.
    """

    path: Path
    sections: dict[str, int]
    undefined: tuple[str, ...]
    stack: int
    external_calls: tuple[str, ...] = ()

    @property
    def flash(self) -> int:
        """.text + .rodata (+ .data, which is stored in flash too)."""
        return self.sections[".text"] + self.sections[".rodata"] + self.sections[".data"]

    @property
    def ram(self) -> int:
        """.data + .bss."""
        return self.sections[".data"] + self.sections[".bss"]


def m4f_flags(is_float: bool, opt: tuple[str, ...] = flags.OPT) -> list[str]:
    """Compiler flags for controller code on the Cortex-M4F."""
    return [*flags.CORTEX_M4F, *flags.c_flags(is_float, opt=opt)]


def double_symbols(undefined: tuple[str, ...] | list[str]) -> list[str]:
    """The undefined symbols that betray double precision (soft-float helpers, and the
    double C99 math functions: their float variants end in f)."""
    return sorted(s for s in undefined if _DOUBLE_HELPER.match(s) or s in MATH_FUNCTIONS)


def _section_sizes(tc: ArmToolchain, obj: Path) -> dict[str, int]:
    out = run([tc.size, "-A", str(obj)], "arm-none-eabi-size")
    sizes = dict.fromkeys(_SIZE_GROUPS, 0)
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            for group in _SIZE_GROUPS:
                if parts[0] == group or parts[0].startswith(group + "."):
                    sizes[group] += int(parts[1])
    return sizes


def _frames(su_files: list[Path]) -> dict[str, int]:
    """Bytes of each function's static frame, from ``-fstack-usage`` (``file:line:col:name``)."""
    lines = [line.split("\t") for su in su_files for line in su.read_text().splitlines()]
    return {loc.rsplit(":", 1)[-1]: int(nbytes) for loc, nbytes, _kind in lines}


def _call_graph(ci_files: list[Path]) -> dict[str, list[str]]:
    edges: dict[str, list[str]] = {}
    pat = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
    for ci in ci_files:
        for m in pat.finditer(ci.read_text()):
            # static functions are titled "file.c:name"
            src, dst = (t.rsplit(":", 1)[-1] for t in m.groups())
            edges.setdefault(src, []).append(dst)
    return edges


def _worst_stack(
    root: str, frames: dict[str, int], edges: dict[str, list[str]]
) -> tuple[int, set[str]]:
    external: set[str] = set()

    def depth(fn: str, seen: frozenset[str]) -> int:
        if fn in seen:
            raise BuildError(f"recursion through {fn}: the stack has no static bound")
        if fn not in frames:
            external.add(fn)
            return 0
        below = [depth(c, seen | {fn}) for c in edges.get(fn, [])]
        return frames[fn] + max(below, default=0)

    return depth(root, frozenset()), external


def compile_controller(
    sources: list[Path],
    build_dir: Path,
    prefix: str,
    is_float: bool,
    opt: tuple[str, ...] = flags.OPT,
) -> ControllerObject:
    """Compile an export's C files for the Cortex-M4F and measure the result."""
    tc = ArmToolchain.find(need_newlib=False)
    # absolute paths: the compiler runs in build_dir (its .su / .ci files land there)
    build_dir = Path(build_dir).resolve()
    sources = [Path(s).resolve() for s in sources]
    build_dir.mkdir(parents=True, exist_ok=True)
    objs = []
    for src in sources:
        obj = build_dir / (src.stem + ".o")
        cmd = [tc.gcc, *m4f_flags(is_float, opt), "-ffunction-sections", "-fdata-sections"]
        cmd += ["-fstack-usage", "-fcallgraph-info=su", f"-I{src.parent}", "-c", str(src)]
        run([*cmd, "-o", str(obj)], "arm-none-eabi-gcc", cwd=build_dir)
        objs.append(obj)
    combined = build_dir / f"{prefix}_controller.o"
    keep = [f"-u{prefix}_{fn}" for fn in API_FUNCTIONS]
    run(
        [tc.ld, "-r", "--gc-sections", *keep, *map(str, objs), "-o", str(combined)],
        "arm-none-eabi-ld",
    )
    su = [build_dir / (s.stem + ".su") for s in sources]
    ci = [build_dir / (s.stem + ".ci") for s in sources]
    stack, external = _worst_stack(f"{prefix}_step", _frames(su), _call_graph(ci))
    nm = run([tc.nm, "-u", str(combined)], "arm-none-eabi-nm").splitlines()
    return ControllerObject(
        combined,
        _section_sizes(tc, combined),
        tuple(sorted({line.split()[-1] for line in nm if line.strip()})),
        stack,
        tuple(sorted(external)),
    )


def link_firmware(
    sources: list[Path],
    elf: Path,
    is_float: bool,
    includes: list[Path],
    opt: tuple[str, ...] = flags.OPT,
) -> Path:
    """Compile ``sources`` with our startup code and link a firmware for mps2-an386.

    The program is built with newlib and semihosting (``librdimon``) for its output.
    """
    tc = ArmToolchain.find()
    elf.parent.mkdir(parents=True, exist_ok=True)
    incs = [f"-I{p}" for p in [*includes, template("target.h").parent]]
    cmd = [tc.gcc, *m4f_flags(is_float, opt), "-DSYMTDC_MCU", *incs]
    cmd += [str(s) for s in sources] + [str(template("startup_mps2_an386.c"))]
    cmd += ["-nostartfiles", "-T", str(template("mps2_an386.ld")), "-o", str(elf)]
    cmd += ["-Wl,--gc-sections", "-Wl,--start-group", "-lm", "-lc", "-lrdimon", "-lgcc"]
    cmd += ["-Wl,--end-group"]
    run(cmd, "arm-none-eabi-gcc (link)")
    return elf


def build_programs(
    export: Export,
    build_dir: Path,
    name: str,
    sources: list[Path],
    opt: tuple[str, ...] = flags.OPT,
    mcu: bool = True,
) -> tuple[Path, Path | None]:
    """Build the program ``c/<name>_main.c`` (its ``<name>_config.h`` in ``build_dir``)
    with the export's C and ``sources``, for the host (``<name>_host``) and, with ``mcu``,
    for the emulated M4F (``<name>.elf``): (host program, firmware or None)."""
    from symtdc.codegen.host import build_shared

    srcs = [template(f"{name}_main.c"), *export.c_sources, *sources]
    incs = [build_dir, export.directory]
    is_float = export.options.is_float
    host_incs = [*incs, template("target.h").parent]
    exe = build_shared(
        srcs, build_dir / f"{name}_host", is_float, host_incs, opt, False, f"host gcc ({name})"
    )
    elf = link_firmware(srcs, build_dir / f"{name}.elf", is_float, incs, opt) if mcu else None
    return exe, elf
