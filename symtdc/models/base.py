"""The model object shared by every robot model: named CasADi Functions.

A model is built from symbolic expressions of M(q), C(q, dq), G(q) and f(dq); this module
turns them into Functions with named inputs and outputs, adds forward dynamics (solved by
an unrolled LDL^T factorisation, never a symbolic inverse) and inverse dynamics.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from symtdc.errors import ParameterError
from symtdc.layout import Layout
from symtdc.params import ArmParams, arm_layout

Friction = Literal["sign", "tanh"]


@dataclass(frozen=True)
class JointLimits:
    """Joint limits of a model read from a file (``inf`` where the file gives none).

    Attributes
    ----------
    lower, upper
        Position limits (rad or m).
    velocity
        Speed limits (rad/s or m/s).
    effort
        Torque or force limits (N m or N).
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


@dataclass(frozen=True)
class RobotModel:
    """A robot model as CasADi Functions of (q, dq, tau, theta).

    Attributes
    ----------
    name
        ``"printed"`` or ``"lagrange"``.
    n
        Number of joints.
    friction
        ``"sign"`` (f = Fc sign(dq) + Fv dq) or ``"tanh"`` (Fc tanh(dq / v_s) + Fv dq).
    friction_velocity
        v_s of the smooth friction (rad/s); unused for ``"sign"``.
    M, C, G, f, fd, id
        ``M(q, theta)``, ``C(q, dq, theta)``, ``G(q, theta)``, ``f(dq, theta)``,
        forward dynamics ``fd(q, dq, tau, theta) -> ddq`` and inverse dynamics
        ``id(q, dq, ddq, theta) -> tau``.
    energy
        ``energy(q, dq, theta) -> (T, V)`` where the model comes from energies, else None.
    bias
        ``bias(q, dq, theta) -> b``, b = C(q, dq) dq + G(q) (recursive models), else None.
    layout
        Layout of theta when the model has its own (URDF models); None for the planar
        arm's :func:`symtdc.params.arm_layout`.
    nominal
        The model's own theta (a URDF's values), or None for the planar presets.
    joint_names, limits
        Names and limits of the joints where the model has them (URDF models).
    source
        Where the model came from (a file path), or None.
    fd_call
        The same forward dynamics as ``fd`` but kept as one call node in the expression
        graphs that use it (CasADi ``never_inline``), or None. The RK4 plant of a URDF
        model calls it 16 times per sample; generated C then holds fd once instead of 16
        inlined copies, which cuts gcc's time on the Panda's closed-loop step from ~37 s
        to ~3–5 s at the same run time (docs/robots.md).
    """

    name: str
    n: int
    friction: Friction
    friction_velocity: float
    M: ca.Function
    C: ca.Function
    G: ca.Function
    f: ca.Function
    fd: ca.Function
    id: ca.Function
    energy: ca.Function | None = None
    bias: ca.Function | None = None
    layout: Layout | None = None
    nominal: tuple[float, ...] | None = field(default=None, repr=False)
    joint_names: tuple[str, ...] = ()
    limits: JointLimits | None = None
    source: str | None = None
    fd_call: ca.Function | None = None

    @property
    def theta_layout(self) -> Layout:
        """Layout of the physical parameter vector theta."""
        return self.layout if self.layout is not None else arm_layout(self.n)

    @property
    def theta_default(self) -> np.ndarray:
        """The model's default theta: a URDF's own values, else the planar preset
        (``ArmParams.paper()`` for ``printed``, ``ArmParams.default(n)`` otherwise)."""
        if self.nominal is not None:
            return np.array(self.nominal, dtype=float)
        return (ArmParams.paper() if self.name == "printed" else ArmParams.default(self.n)).pack()


def friction_expr(dq: ca.SX, Fc: ca.SX, Fv: ca.SX, kind: Friction, velocity: float) -> ca.SX:
    """Friction torque f(dq).

    ``"sign"`` is the paper's f = Fc sign(dq) (plus Fv dq). ``"tanh"`` replaces sign by
    tanh(dq / v_s), a smooth stand-in for variable-step integrators (docs/simulation.md).
    """
    if kind == "sign":
        return Fc * ca.sign(dq) + Fv * dq
    if kind == "tanh":
        if not velocity > 0:
            raise ParameterError(
                f"friction_velocity: must be > 0 for tanh friction, got {velocity}"
            )
        return Fc * ca.tanh(dq / velocity) + Fv * dq
    raise ParameterError(f"friction: expected 'sign' or 'tanh', got {kind!r}")


def ldl_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    """Solve A x = b for symmetric positive definite A by an unrolled LDL^T.

    The expression graph grows as n^3 / 6 operations, instead of the combinatorial growth
    of a symbolic inverse, so forward dynamics stay cheap for n = 6 and beyond.

    Written with N = -L and rho_j = -1 / D_j, so that each pivot costs one division and
    every use of it is a product: CasADi rewrites x * (1 / D) back into x / D, but keeps
    x * (-1 / D) a product, and the signs fold into additions (D_j = A_jj + sum_k N_jk
    E_jk, E_ij = A_ij + sum_k N_ik E_jk, N_ij = E_ij rho_j, y_i = b_i + sum_k N_ik y_k,
    x_i = sum_k N_ki x_k - y_i rho_i). At n = 6 that is 6 divisions instead of 21, and a
    pivot divided by parameters only is computed once per sample in a closed-loop step.
    Each sum starts from its oldest term and ends with the newest, so the chain of
    dependent operations from one pivot to the next is one division, two products and
    one addition (docs/models.md, "Forward dynamics").
    """
    n = A.shape[0]
    N: list[list[ca.SX]] = [[ca.SX(0)] * n for _ in range(n)]  # N = -L
    E: list[list[ca.SX]] = [[ca.SX(0)] * n for _ in range(n)]  # E_ij = L_ij D_j
    rho: list[ca.SX] = [ca.SX(0)] * n  # -1 / D_j

    def total(first: ca.SX, terms: list[ca.SX]) -> ca.SX:
        for t in terms:
            first = first + t
        return first

    for j in range(n):
        rho[j] = -1 / total(A[j, j], [N[j][k] * E[j][k] for k in range(j)])
        for i in range(j + 1, n):
            E[i][j] = total(A[i, j], [N[i][k] * E[j][k] for k in range(j)])
            N[i][j] = E[i][j] * rho[j]
    y: list[ca.SX] = []
    for i in range(n):
        y.append(total(b[i], [N[i][k] * y[k] for k in range(i)]))
    x: list[ca.SX] = [ca.SX(0)] * n
    for i in reversed(range(n)):
        # x_{i+1}, the newest, last
        terms = [N[k][i] * x[k] for k in reversed(range(i + 1, n))]
        yr = y[i] * rho[i]
        x[i] = total(terms[0] - yr, terms[1:]) if terms else -yr
    return ca.vertcat(*x)


def assemble(
    name: str,
    q: ca.SX,
    dq: ca.SX,
    theta: ca.SX,
    M: ca.SX,
    C: ca.SX,
    G: ca.SX,
    f: ca.SX,
    friction: Friction,
    friction_velocity: float,
    energy: tuple[ca.SX, ca.SX] | None = None,
    Cdq: ca.SX | None = None,
    solve: Callable[[ca.SX], ca.SX] | None = None,
) -> RobotModel:
    """Wrap symbolic M, C, G, f (in symbols q, dq, theta) into a :class:`RobotModel`.

    ``Cdq`` is an equal but cheaper expression of C(q, dq) dq for the dynamics, when the
    model has one; by default C dq is formed from C. ``solve(tau)``, when given, is an
    equal but cheaper expression of the forward dynamics ddq = M^-1 (tau - C dq - G - f)
    for the torque symbol ``tau``; by default M is factorised (:func:`ldl_solve`).
    """
    n = q.shape[0]
    tau = ca.SX.sym("tau", n)
    ddq = ca.SX.sym("ddq", n)
    c = ca.mtimes(C, dq) if Cdq is None else Cdq
    fd_expr = ldl_solve(M, tau - c - G - f) if solve is None else solve(tau)
    tau_expr = ca.mtimes(M, ddq) + c + G + f
    pre = f"{name}_"
    en = None
    if energy is not None:
        en = ca.Function(
            pre + "energy", [q, dq, theta], list(energy), ["q", "dq", "theta"], ["T", "V"]
        )
    return RobotModel(
        name=name,
        n=n,
        friction=friction,
        friction_velocity=float(friction_velocity),
        M=ca.Function(pre + "M", [q, theta], [M], ["q", "theta"], ["M"]),
        C=ca.Function(pre + "C", [q, dq, theta], [C], ["q", "dq", "theta"], ["C"]),
        G=ca.Function(pre + "G", [q, theta], [G], ["q", "theta"], ["G"]),
        f=ca.Function(pre + "f", [dq, theta], [f], ["dq", "theta"], ["f"]),
        fd=ca.Function(
            pre + "fd", [q, dq, tau, theta], [fd_expr], ["q", "dq", "tau", "theta"], ["ddq"]
        ),
        id=ca.Function(
            pre + "id", [q, dq, ddq, theta], [tau_expr], ["q", "dq", "ddq", "theta"], ["tau"]
        ),
        energy=en,
    )


def symbols(n: int) -> tuple[ca.SX, ca.SX, ca.SX, dict[str, ca.SX]]:
    """Fresh symbols q, dq, theta and the named blocks of theta."""
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    lay = arm_layout(n)
    theta = ca.SX.sym("theta", lay.size)
    blocks = {name: theta[lay.slice(name)] for name in lay.names}
    return q, dq, theta, blocks
