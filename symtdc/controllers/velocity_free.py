"""The velocity-free adaptive TDC, eq. (21): the adaptive gradient-estimator TDC (15) on
the observer (18).

    tau = tau_{t-L} - Mbar ddq̂_{t-L} + Mbar [ddq_d + K_D (dq_d - dq̂) + K_P (q_d - q)]
          + Mbar K̂_GE (ė̂ + K_D e + K_P ∫e dt)

with dq̂ and ddq̂ from the observer (docs/controllers.md). That it runs on the observer
only is its row of the controller table (``velocities=("observer",)``), checked there.
"""

from __future__ import annotations

from symtdc.controllers.age import build_named
from symtdc.controllers.base import Controller, Gains
from symtdc.controllers.options import BuildOptions


def build(options: BuildOptions, gains: Gains) -> Controller:
    """The velocity-free adaptive TDC, eq. (21): :func:`symtdc.controllers.age.build` on
    the observer.

    It measures q only (plus, for F = ``paper``/``tde`` with the ``ideal`` measurement,
    the delayed acceleration F is built from); every velocity and acceleration in the law
    comes from the observer (18).
    """
    return build_named("velocity-free", options, gains)


__all__ = ["build"]
