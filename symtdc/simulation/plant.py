"""The plant a run integrates: which one (:class:`PlantOptions`), and symtdc's own
over one sample interval (:func:`plant_step`, :class:`IntegratorOptions`).

**Which plant.** symtdc's own, or MuJoCo (the ``mujoco`` extra).

:class:`PlantOptions` is one field of :class:`~symtdc.experiment.Experiment`; its
fields are the ``--plant``, ``--mjcf``, ``--mujoco-integrator``, ``--mujoco-timestep``,
``--contacts`` and ``--unmodeled`` options of ``simulate``, ``sweep`` and ``tune``.
The MuJoCo plant itself is :mod:`symtdc.simulation.mujoco_plant` (docs/mujoco.md).

The unmodeled dynamics, declared once in :data:`UNMODELED` (their names, sizes and units
are tabled in docs/mujoco.md), are what the MuJoCo plant adds to the model the
controller was built for.

**symtdc's own plant**, over one sample interval, integrated by ``casadi.integrator``. The
state is x = (q, dq). Over [t_k, t_k + h) the torque is held (zero-order hold), so the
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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import casadi as ca

from symtdc import _validate as v
from symtdc._outputs import record
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.models.base import RobotModel
from symtdc.options import option

PlantName = Literal["symtdc", "mujoco"]
PLANTS: tuple[str, ...] = ("symtdc", "mujoco")
#: MuJoCo integrators by our name -> the name of its ``mjtIntegrator`` member
MUJOCO_INTEGRATORS: dict[str, str] = {
    "rk4": "mjINT_RK4",
    "euler": "mjINT_EULER",
    "implicit": "mjINT_IMPLICIT",
    "implicitfast": "mjINT_IMPLICITFAST",
}
#: what ``pip`` installs for ``--plant mujoco``
MUJOCO_INSTALL_HINT = "pip install 'symtdc[mujoco]'"


@dataclass(frozen=True)
class UnmodeledTerm:
    """One kind of dynamics the MuJoCo plant adds (module docstring).

    Parameters
    ----------
    name
        The ``--unmodeled`` name.
    per_joint
        One value for every joint, or one per joint; else one value.
    unit
        Its unit.
    description
        What it adds.
    """

    name: str
    per_joint: bool
    unit: str
    description: str


#: The unmodeled dynamics by name (``payload@BODY`` is ``payload`` on another body).
UNMODELED: dict[str, UnmodeledTerm] = {
    t.name: t
    for t in (
        UnmodeledTerm("damping", True, "N m s/rad", "viscous joint damping added"),
        UnmodeledTerm("armature", True, "kg m^2", "rotor inertia added to the joint"),
        UnmodeledTerm("frictionloss", True, "N m", "MuJoCo dry friction added to the joint"),
        UnmodeledTerm(
            "payload",
            False,
            "kg",
            "point mass at the robot's payload frame (payload@BODY: at MuJoCo body BODY)",
        ),
    )
}


def unmodeled_kind(name: str) -> tuple[UnmodeledTerm, str | None]:
    """The term of an ``--unmodeled`` name and its body (``payload@BODY``), or a one-line
    :class:`UnknownNameError`."""
    head, at, body = name.partition("@")
    term = UNMODELED.get(head)
    if term is None or (at and (head != "payload" or not body)):
        raise UnknownNameError(
            f"--unmodeled {name}: unknown name; expected one of {list(UNMODELED)} or payload@BODY"
        )
    return term, (body if at else None)


def check_unmodeled(values: Mapping[str, Sequence[float]], n: int | None = None) -> None:
    """Refuse unknown names, negative or non-finite values, and (given the joint count
    ``n``) a per-joint term with neither 1 nor n values."""
    payloads = [k for k in values if k.partition("@")[0] == "payload"]
    if len(payloads) > 1:
        raise ParameterError(f"--unmodeled: one payload only, got {payloads}")
    for name, vals in values.items():
        term, _ = unmodeled_kind(name)
        vals = tuple(vals)
        if not vals or not all(math.isfinite(x) and x >= 0 for x in vals):
            raise ParameterError(
                f"--unmodeled {name}: expected finite values >= 0 ({term.unit}), got {list(vals)}"
            )
        if not term.per_joint and len(vals) != 1:
            raise ParameterError(f"--unmodeled {name}: expected one value, got {len(vals)}")
        if term.per_joint and n is not None and len(vals) not in (1, n):
            raise ParameterError(
                f"--unmodeled {name}: expected 1 or {n} values (one per joint), got {len(vals)}"
            )


@dataclass(frozen=True)
class PlantOptions:
    """The plant of a run.

    Parameters
    ----------
    name
        ``"symtdc"`` (the CasADi plant of :mod:`symtdc.simulation.plant`) or ``"mujoco"``.
    mjcf
        An MJCF file for the MuJoCo plant instead of the controller's URDF.
    mujoco_integrator
        MuJoCo's integrator (:data:`MUJOCO_INTEGRATORS`).
    mujoco_timestep
        MuJoCo's timestep (s); None takes h / substeps, symtdc's own RK4 step.
    contacts
        Keep MuJoCo's contacts (off by default: the arm moves in free space).
    unmodeled
        Dynamics added to the MuJoCo plant only (module docstring), by name.
    """

    name: PlantName = option(
        "symtdc",
        flag="--plant",
        choices=PLANTS,
        help="plant: 'symtdc' the CasADi model the controller was built on, 'mujoco' "
        f"MuJoCo from the same URDF or --mjcf ({MUJOCO_INSTALL_HINT}; docs/mujoco.md)",
    )
    mjcf: str | None = option(
        None, metavar="PATH", help="with --plant mujoco: an MJCF file as the plant"
    )
    mujoco_integrator: str = option(
        "rk4", choices=tuple(MUJOCO_INTEGRATORS), help="with --plant mujoco: MuJoCo's integrator"
    )
    mujoco_timestep: float | None = option(
        None,
        type=float,
        help="with --plant mujoco: MuJoCo's timestep (s), a whole fraction of h; "
        "default h / --substeps",
    )
    contacts: bool = option(
        False, kind="switch", help="with --plant mujoco: keep MuJoCo's contacts (off by default)"
    )
    unmodeled: Mapping[str, Sequence[float]] = option(
        factory=dict,
        flag="--unmodeled",
        kind="sets",
        metavar="NAME=VALUES",
        help="with --plant mujoco: dynamics the controller does not know, added to the "
        "plant: damping (N m s/rad), armature (kg m^2), frictionloss (N m), one value or "
        "one per joint; payload (kg) at the payload frame, or payload@BODY; repeatable",
    )

    def __post_init__(self) -> None:
        if self.name not in PLANTS:
            raise UnknownNameError(
                f"plant (--plant): unknown name {self.name!r}; expected {PLANTS}"
            )
        if self.mujoco_integrator not in MUJOCO_INTEGRATORS:
            raise UnknownNameError(
                f"mujoco integrator (--mujoco-integrator): unknown name "
                f"{self.mujoco_integrator!r}; expected one of {list(MUJOCO_INTEGRATORS)}"
            )
        if self.mujoco_timestep is not None and not (
            math.isfinite(self.mujoco_timestep) and self.mujoco_timestep > 0
        ):
            raise ParameterError(
                f"mujoco timestep (--mujoco-timestep): expected a number > 0, got "
                f"{self.mujoco_timestep!r}"
            )
        try:
            clean = {str(k): tuple(float(x) for x in v) for k, v in self.unmodeled.items()}
        except (TypeError, ValueError):
            raise ParameterError(
                f"unmodeled (--unmodeled): expected NAME -> numbers, got {self.unmodeled!r}"
            ) from None
        object.__setattr__(self, "unmodeled", clean)
        check_unmodeled(self.unmodeled)
        if self.name == "symtdc":
            given = [
                flag
                for flag, bad in (
                    ("--mjcf", self.mjcf is not None),
                    ("--mujoco-integrator", self.mujoco_integrator != "rk4"),
                    ("--mujoco-timestep", self.mujoco_timestep is not None),
                    ("--contacts", self.contacts),
                    ("--unmodeled", bool(self.unmodeled)),
                )
                if bad
            ]
            if given:
                raise ParameterError(f"{', '.join(given)}: apply with --plant mujoco only")

    @property
    def mujoco(self) -> bool:
        """Whether the plant is MuJoCo."""
        return self.name == "mujoco"

    def substeps(self, h: float, rk_substeps: int) -> int:
        """MuJoCo steps per sample h: h / timestep, a whole number (default the RK4
        substeps of symtdc's plant)."""
        if self.mujoco_timestep is None:
            return rk_substeps
        ratio = h / self.mujoco_timestep
        k = round(ratio)
        if k < 1 or abs(ratio - k) > 1e-9 * ratio:
            raise ParameterError(
                f"mujoco timestep (--mujoco-timestep): h = {h:g} s must be a whole number of "
                f"timesteps, got {self.mujoco_timestep:g} s (h / timestep = {ratio:.6g})"
            )
        return k

    #: Plain-JSON view
    as_dict = record


def require_mujoco() -> object:
    """The ``mujoco`` module, or a one-line error naming the install command."""
    from symtdc.models.urdf.load import MissingExtraError

    try:
        import mujoco
    except ImportError:
        raise MissingExtraError(
            f"--plant mujoco needs MuJoCo, which is not installed: {MUJOCO_INSTALL_HINT}"
        ) from None
    return mujoco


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
