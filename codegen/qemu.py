"""Run a firmware on QEMU's mps2-an386 (Cortex-M4F) and collect its semihosting output.

With ``icount_shift`` set, QEMU advances virtual time by 2**shift ns per instruction,
deterministically; SysTick, clocked at the board's 25 MHz, then counts instructions
(codegen/replay.py turns ticks into instructions with a calibration).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from symtdc.codegen.errors import TargetRunError
from symtdc.codegen.toolchain import first_diagnostic, qemu_arm, save_log

BOARD = "mps2-an386"


def run_firmware(elf: Path, icount_shift: int | None = None, timeout: float = 300) -> str:
    """Run ``elf`` to its exit and return what it printed.

    Raises
    ------
    TargetRunError
        If QEMU fails, times out, or the program exits non-zero or without ``END``.
    """
    cmd = [qemu_arm(), "-M", BOARD, "-nographic", "-monitor", "none", "-serial", "none"]
    cmd += ["-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    if icount_shift is not None:
        cmd += ["-icount", f"shift={icount_shift}"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise TargetRunError(f"QEMU timed out after {timeout:g} s running {elf}") from None
    if proc.returncode != 0 or "END" not in proc.stdout:
        out = proc.stdout + proc.stderr
        raise TargetRunError(
            f"running {elf} on QEMU {BOARD}: exit {proc.returncode}, "
            f"{first_diagnostic(out[-2000:])}{save_log(elf, out)}"
        )
    return proc.stdout


def run_host(exe: Path, timeout: float = 300) -> str:
    """Run a host build of the same program and return what it printed."""
    try:
        proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise TargetRunError(f"{exe} timed out after {timeout:g} s") from None
    if proc.returncode != 0 or "END" not in proc.stdout:
        out = proc.stdout + proc.stderr
        raise TargetRunError(
            f"running {exe}: exit {proc.returncode}, {first_diagnostic(out[-2000:])}"
            f"{save_log(exe, out)}"
        )
    return proc.stdout
