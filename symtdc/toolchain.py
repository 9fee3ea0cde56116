"""Finding external programs (compilers, emulators) on PATH.

The one lookup of the project: the simulator's compiled and JIT modes, the cache of
compiled Functions and the C generator all ask here, so a missing program always gives
the same message, naming the Debian package that provides it.
"""

from __future__ import annotations

import shutil

from symtdc.errors import ToolchainNotFoundError

#: program -> Debian package that provides it
DEBIAN_PACKAGES: dict[str, str] = {
    "gcc": "gcc",
    "arm-none-eabi-gcc": "gcc-arm-none-eabi",
    "arm-none-eabi-size": "binutils-arm-none-eabi (installed with gcc-arm-none-eabi)",
    "arm-none-eabi-nm": "binutils-arm-none-eabi (installed with gcc-arm-none-eabi)",
    "arm-none-eabi-ld": "binutils-arm-none-eabi (installed with gcc-arm-none-eabi)",
    "qemu-system-arm": "qemu-system-arm",
    "newlib": "libnewlib-arm-none-eabi",
}


def find_tool(program: str) -> str:
    """Path of ``program`` on PATH.

    Raises
    ------
    ToolchainNotFoundError
        Naming the Debian package to install.
    """
    path = shutil.which(program)
    if path is None:
        pkg = DEBIAN_PACKAGES.get(program, program)
        first = pkg.split()[0] if " " not in pkg else "gcc-arm-none-eabi"
        raise ToolchainNotFoundError(
            f"{program} not found on PATH; install the Debian package {pkg} "
            f"(apt-get install {first})"
        )
    return path


def have_tool(program: str) -> bool:
    """Whether ``program`` is on PATH."""
    return shutil.which(program) is not None
