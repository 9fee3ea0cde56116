"""The cross toolchain and QEMU, and running them with errors that say what to install.

Programs are found by the one lookup of the project, :func:`symtdc.toolchain.find_tool`
(re-exported here).
"""

from __future__ import annotations

import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from symtdc.codegen import flags
from symtdc.codegen.errors import BuildError, ToolchainNotFoundError
from symtdc.toolchain import find_tool

__all__ = ["ArmToolchain", "find_tool", "host_gcc", "qemu_arm", "run"]


def run(cmd: Sequence[str], what: str, cwd: Path | None = None, timeout: float = 300) -> str:
    """Run a tool and return its stdout.

    Raises
    ------
    BuildError
        In one line: the step, the file it was making (its ``-o``) or reading, the
        first diagnostic, and where the whole output was saved (``<output>.log``).
    """
    target = _target(cmd)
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


def _target(cmd: Sequence[str]) -> str:
    """The file a command makes (its ``-o``), else its last argument."""
    args = list(cmd)
    if "-o" in args[:-1]:
        return args[args.index("-o") + 1]
    return args[-1] if args else "?"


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


def host_gcc() -> str:
    """Path of the host gcc (Debian package gcc)."""
    return find_tool("gcc")


def qemu_arm() -> str:
    """Path of qemu-system-arm (Debian package qemu-system-arm)."""
    return find_tool("qemu-system-arm")
