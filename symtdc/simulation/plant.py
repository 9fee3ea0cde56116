"""The plant over one sample interval, integrated by ``casadi.integrator``.

The state is x = (q, dq). Over [t_k, t_k + h) the torque is held (zero-order hold), so the
interval map is x_{k+1} = Phi(x_k, tau_k, theta). It also returns the plant's
acceleration at the end of the interval under that torque, the ``ddq_prev`` reading of
the next sample.

``rk``
    CasADi's fixed-step RK4 with ``substeps`` steps per sample, built with
    ``simplify=True`` and expanded to SX, so it can be code generated and JIT-compiled.
    sign(dq) is evaluated at each stage as it is; the step does not detect zero
    crossings of dq.
``cvodes`` / ``idas``
    Variable-step SUNDIALS solvers (BDF). They need a smooth right-hand side, so the
    model must use ``friction="tanh"`` (docs/simulation.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import casadi as ca

from symtdc import _validate as v
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.models.base import RobotModel
from symtdc.options import option

IntegratorName = Literal["rk", "cvodes", "idas"]
INTEGRATORS: tuple[str, ...] = get_args(IntegratorName)


@dataclass(frozen=True)
class IntegratorOptions:
    """How the plant is integrated over one sample.

    Parameters
    ----------
    name
        ``"rk"``, ``"cvodes"`` or ``"idas"``.
    substeps
        RK4 steps per sample (``rk`` only), >= 1.
    abstol, reltol
        Tolerances of the variable-step solvers.
    """

    name: IntegratorName = option(
        "rk", flag="--integrator", choices=INTEGRATORS, help="plant integrator"
    )
    substeps: int = option(4, type=int, help="RK4 steps per sample (rk only)")
    abstol: float = 1e-10
    reltol: float = 1e-9

    def __post_init__(self) -> None:
        if self.name not in INTEGRATORS:
            raise UnknownNameError(
                f"integrator: unknown name {self.name!r}; expected one of {list(INTEGRATORS)}"
            )
        object.__setattr__(self, "substeps", v.positive_int("substeps", self.substeps))
        v.scalar("abstol", self.abstol, sign="positive")
        v.scalar("reltol", self.reltol, sign="positive")


def plant_step(
    model: RobotModel, h: float, opts: IntegratorOptions, *, inline: bool = False
) -> ca.Function:
    """The interval map ``(x, tau, theta) -> (x_next, ddq_end)`` over one sample h.

    With ``rk``, a model's ``fd_call`` (URDF models) stays one call node per evaluation
    unless ``inline`` (the PIL program needs one flat kernel without work arrays).
    """
    h = v.scalar("h", h, sign="positive")
    if opts.name != "rk" and model.friction == "sign":
        raise ParameterError(
            f"integrator {opts.name!r} cannot step through sign(dq) friction: build the model "
            "with friction='tanh' (the CLI does this for you)"
        )
    n = model.n
    x = ca.SX.sym("x", 2 * n)
    u = ca.SX.sym("u", n + model.theta_layout.size)  # [tau; theta]
    tau, theta = u[:n], u[n:]
    fd = (
        model.fd_call
        if (model.fd_call is not None and opts.name == "rk" and not inline)
        else model.fd
    )
    ode = ca.vertcat(x[n:], fd(x[:n], x[n:], tau, theta))
    dae = {"x": x, "p": u, "ode": ode}
    if opts.name == "rk":
        integ = ca.integrator(
            "plant_rk",
            "rk",
            dae,
            0.0,
            h,
            {"number_of_finite_elements": opts.substeps, "simplify": True},
        ).expand()
    else:
        integ = ca.integrator(
            f"plant_{opts.name}",
            opts.name,
            dae,
            0.0,
            h,
            {"abstol": opts.abstol, "reltol": opts.reltol},
        )
    X = ca.MX.sym("x", 2 * n)
    T = ca.MX.sym("tau", n)
    TH = ca.MX.sym("theta", model.theta_layout.size)
    xf = integ(x0=X, p=ca.vertcat(T, TH))["xf"]
    a_end = fd(xf[:n], xf[n:], T, TH)
    fn = ca.Function(
        "plant_step", [X, T, TH], [xf, a_end], ["x", "tau", "theta"], ["x_next", "ddq_end"]
    )
    return fn.expand() if opts.name == "rk" else fn
