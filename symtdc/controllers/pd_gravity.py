"""Baseline: PD control plus gravity compensation, per joint.

    tau = K_P (q_d − q) + K_D (q̇_d − q̇) + Ḡ(q)

Ḡ(q) is the gravity torque of the nominal model (``options.model``, by default
``printed`` for n = 2 and ``lagrange`` otherwise; a URDF model by its name, e.g.
``robot:panda``) at its nominal parameters (:meth:`symtdc.params.ArmParams.default`, or
a URDF's own theta), baked into the step as constants: like the
observer's F = ``model``, it is what the controller believes, not the simulated plant (a
``--set m1=...`` changes the plant only). Unlike the TDC family, K_P and K_D are torques
per error (N m/rad, N m s/rad), not rates, and there is no time delay estimate.

q̇ is measured (``ideal``) or the backward difference of q (``difference``), from the
same front end as TDC (:mod:`symtdc.controllers.base`); that front end also keeps the
torque history TDC reads, which this law leaves unused.

This module and its row in :mod:`symtdc.controllers.table` are the whole controller:
the worked example of docs/controllers.md, "Adding a controller".
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from symtdc.controllers.base import Controller, Gains, TDEFrontEnd, Vector, gain, make_controller
from symtdc.controllers.family import BuildOptions
from symtdc.models import default_params, load_model


@dataclass(frozen=True)
class PDGravityGains(Gains):
    """Diagonal PD gains in torque units.

    Parameters
    ----------
    KP
        Diagonal of K_P (N m/rad), >= 0.
    KD
        Diagonal of K_D (N m s/rad), >= 0.
    """

    KP: Vector = gain("diagonal of K_P (N m/rad)", "N m/rad", "diagonal >= 0")
    KD: Vector = gain("diagonal of K_D (N m s/rad)", "N m s/rad", "diagonal >= 0")

    @classmethod
    def default(cls, n: int) -> PDGravityGains:
        """K_P = diag{1000, 500} N m/rad, K_D = diag{60, 30} N m s/rad for n = 2; joint 1's
        values on every joint otherwise (our choice, not the paper's: docs/controllers.md).
        """
        if n == 2:
            return cls(KP=(1000.0, 500.0), KD=(60.0, 30.0))
        return cls(KP=(1000.0,) * n, KD=(60.0,) * n)


def build(options: BuildOptions, gains: Gains) -> Controller:
    """Build PD + gravity compensation (module docstring) as a contract controller."""
    n = options.n
    front = TDEFrontEnd(
        n, options.h, options.delay_steps, options.measurement, options.warm_start,
        velocity=True, acceleration=False,
    )  # fmt: skip
    model = load_model(options.nominal_model, n)
    theta = ca.DM(default_params(model).pack())

    def law(z, y, r, p):  # type: ignore[no-untyped-def]
        sig = front.signals(z, y)
        gravity = model.G(sig.q, theta)
        tau = p["KP"] * (r["qd"] - sig.q) + p["KD"] * (r["dqd"] - sig.dq) + gravity
        return tau, front.update(z, y, tau)

    opts = {**front.describe(), "model": options.nominal_model}
    return make_controller(
        "pd-gravity", n, options.h, options.delay_steps, gains, front.z_fields(),
        front.y_fields(), law, opts,
    )  # fmt: skip


__all__ = ["PDGravityGains", "build"]
