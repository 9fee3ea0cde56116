"""The toolchain of generated code: template files write its text, programs on PATH build it.

Every file the toolkit generates (C sources, headers, Makefiles, READMEs) is written from
a Jinja2 template that lives beside the code as package data, in the ``templates/``
folder of the package that generates it (``symtdc.codegen``, ``symtdc.simulation``,
``symtdc.realtime``, ...): C stays C, readable and greppable, and no Python source holds
C text. One environment per package (:func:`render`):

- ``StrictUndefined``: a name missing from the context is an error, never an empty string;
- ``keep_trailing_newline``: a template's final newline is kept, so output is byte-exact;
- ``trim_blocks`` and ``lstrip_blocks``: a line holding only a ``{% ... %}`` tag leaves
  nothing in the output, so loops and conditions can sit on their own lines;
- no autoescaping (this is C, not HTML).

The programs that build and run it (compilers, emulators) are found by the one lookup of
the project, :func:`find_tool`: the simulator's compiled and JIT modes, the cache of
compiled Functions and the C generator all ask here, so a missing program always gives
the same message, naming the Debian package that provides it.
"""

from __future__ import annotations

import functools
import shutil
from typing import Any

from symtdc.errors import ToolchainNotFoundError

FOLDER = "templates"


@functools.cache  # keyed by the package name (a value)
def environment(package: str) -> Any:
    """The Jinja2 environment of ``package``'s ``templates/`` folder."""
    from importlib import resources  # not at start-up: only a build renders

    import jinja2

    root = resources.files(package) / FOLDER
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(root)),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render(package: str, name: str, **context: Any) -> str:
    """Render template ``name`` of ``package`` (e.g. ``"symtdc.codegen"``, ``"capi.h.j2"``)."""
    return str(environment(package).get_template(name).render(**context))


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
