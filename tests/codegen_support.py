"""Tool checks shared by the codegen tests, under the suite's CI rule.

A missing tool skips a toolchain test locally, with the reason and the Debian package
to install; under CI (``CI`` set) it fails, never skips (tests/conftest.py).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

import pytest

from symtdc.codegen.errors import ToolchainNotFoundError
from symtdc.codegen.toolchain import ArmToolchain, host_gcc, qemu_arm

T = TypeVar("T")


def _require(find: Callable[[], T]) -> T:
    try:
        return find()
    except ToolchainNotFoundError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"toolchain test in CI: {exc}")
        pytest.skip(f"toolchain test: {exc}")


def require_host_gcc() -> str:
    """Host gcc, or skip (fail under CI)."""
    return _require(host_gcc)


def require_arm() -> ArmToolchain:
    """arm-none-eabi-gcc with binutils and newlib, or skip (fail under CI)."""
    return _require(ArmToolchain.find)


def require_qemu() -> str:
    """The ARM toolchain and qemu-system-arm, or skip (fail under CI)."""
    require_arm()
    return _require(qemu_arm)
