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
        With the command and its output, if it fails or times out.
    """
    try:
        proc = subprocess.run(
            list(cmd), cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        raise BuildError(f"{what}: timed out after {timeout:g} s: {' '.join(cmd)}") from None
    if proc.returncode != 0:
        raise BuildError(
            f"{what} failed (exit {proc.returncode}): {' '.join(cmd)}\n"
            f"{proc.stdout[-4000:]}{proc.stderr[-4000:]}"
        )
    return proc.stdout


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
