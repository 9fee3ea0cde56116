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
