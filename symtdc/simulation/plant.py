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


#: a plant whose fused RK4 sample would exceed this many operations is split (below).
#: Besides gcc's time, the split C also runs faster from about here: the fused 6-link
#: sample is one function of 126 kB of machine code, split its largest is the 29 kB RK4
#: step. CPU time of the compiled 10 s tdc run: 6 links 23 ms split against 27 ms
#: fused, 5 links 17 against 19 ms, 4 links (4 400 operations) 12.7 ms split against
#: 11.9 ms fused (docs/performance.md, "What the numbers say")
SPLIT_OPERATIONS = 5_000


def splits(model: RobotModel, opts: IntegratorOptions) -> bool:
    """Whether :func:`plant_step` splits the sample of ``model`` into calls: for ``rk``
    when the fused sample (4 dynamics evaluations per RK4 step, one more at the end)
    would exceed :data:`SPLIT_OPERATIONS` operations. A model with its own ``fd_call``
    (URDF models) keeps its dynamics as call nodes instead."""
    if opts.name != "rk" or model.fd_call is not None:
        return False
    return model.fd.n_instructions() * (4 * opts.substeps + 1) > SPLIT_OPERATIONS


def plant_step(
    model: RobotModel,
    h: float,
    opts: IntegratorOptions,
    *,
    inline: bool = False,
    split: bool | None = None,
) -> ca.Function:
    """The interval map ``(x, tau, theta) -> (x_next, ddq_end)`` over one sample h.

    With ``rk``, a model's ``fd_call`` (URDF models) stays one call node per evaluation
    unless ``inline`` (the PIL program needs one flat kernel without work arrays). A
    model without one is one SX Function, or, when ``split`` (default: :func:`splits`;
    never with ``inline``), an MX Function that calls one RK4 step Function ``substeps``
    times and the dynamics once: the generated C then holds one step, not ``substeps``
    copies of it, which keeps gcc's time in check for many links and the code within
    the instruction cache (at the price of the parameter-only terms being computed once
    per call instead of once per sample).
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
    if split is None:
        split = splits(model, opts)
    if opts.name == "rk" and split and not inline and model.fd_call is None:
        return _split_rk(model, h, opts, dae)
    rk = opts.name == "rk"
    settings = (
        {"number_of_finite_elements": opts.substeps, "simplify": True}
        if rk
        else {"abstol": opts.abstol, "reltol": opts.reltol}
    )
    integ = ca.integrator(f"plant_{opts.name}", opts.name, dae, 0.0, h, settings)
    if rk:
        integ = integ.expand()
    X = ca.MX.sym("x", 2 * n)
    T = ca.MX.sym("tau", n)
    TH = ca.MX.sym("theta", model.theta_layout.size)
    xf = integ(x0=X, p=ca.vertcat(T, TH))["xf"]
    a_end = fd(xf[:n], xf[n:], T, TH)
    fn = ca.Function(
        "plant_step", [X, T, TH], [xf, a_end], ["x", "tau", "theta"], ["x_next", "ddq_end"]
    )
    return fn.expand() if rk else fn


def _split_rk(model: RobotModel, h: float, opts: IntegratorOptions, dae: dict) -> ca.Function:
    """The ``rk`` plant as calls of a one-step Function (see :func:`plant_step`)."""
    n, nth = model.n, model.theta_layout.size
    one = ca.integrator(
        "plant_rk_step", "rk", dae, 0.0, h / opts.substeps,
        {"number_of_finite_elements": 1, "simplify": True},
    ).expand()  # fmt: skip
    xs, us = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n + nth)
    rk_step = ca.Function("rk_step", [xs, us], [one(x0=xs, p=us)["xf"]], {"cse": True})
    q, dq, tau, th = (
        ca.SX.sym("q", n),
        ca.SX.sym("dq", n),
        ca.SX.sym("tau", n),
        ca.SX.sym("th", nth),
    )
    fd = ca.Function("plant_fd", [q, dq, tau, th], [model.fd(q, dq, tau, th)], {"cse": True})
    X, T, TH = ca.MX.sym("x", 2 * n), ca.MX.sym("tau", n), ca.MX.sym("theta", nth)
    xf = X
    for _ in range(opts.substeps):
        xf = rk_step(xf, ca.vertcat(T, TH))
    a_end = fd(xf[:n], xf[n:], T, TH)
    return ca.Function(
        "plant_step", [X, T, TH], [xf, a_end], ["x", "tau", "theta"], ["x_next", "ddq_end"]
    )
