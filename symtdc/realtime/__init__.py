"""A controller's C, callable from Python at C speed, for the user's own loop.

:class:`RealtimeController` builds any row of the controller table into the C of
``symtdc codegen --target host`` (the same kernel, C API and flags), loads it, and keeps
the controller's state in C; :class:`RealtimeBatch` steps K of them in one call. The
libraries are cached like every compiled library of symtdc. See docs/realtime.md.

This package sits beside :mod:`symtdc.codegen` (it imports it); the core of symtdc does
not import it (docs/architecture.md).
"""

from symtdc.realtime.controller import (
    RealtimeBatch,
    RealtimeController,
    RealtimeInputError,
    RealtimeStepError,
)

__all__ = ["RealtimeBatch", "RealtimeController", "RealtimeInputError", "RealtimeStepError"]
