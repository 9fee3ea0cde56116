"""The n-link planar serial arm derived by Euler–Lagrange.

Angles follow the paper: q1 from the horizontal, q_i (i > 1) relative to link i-1. Link i
has mass m_i at distance lc_i from joint i along the link (lc = l: point mass at the link
end, the default) and inertia I_i about its centre of mass. With absolute angles
phi_i = q_1 + ... + q_i:

    T = sum_i 1/2 m_i |v_ci|^2 + 1/2 I_i (dphi_i)^2,   V = sum_i m_i g y_ci,

M = d^2 T / d dq^2, G = dV/dq, and C from the Christoffel symbols of M
(C_ij = sum_k c_ijk dq_k, c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)).
"""

from __future__ import annotations

import casadi as ca

from symtdc.models.base import Friction, RobotModel, assemble, friction_expr, symbols


def christoffel_coriolis(M: ca.SX, q: ca.SX, dq: ca.SX) -> ca.SX:
    """Coriolis matrix C(q, dq) from the Christoffel symbols of the first kind of M(q)."""
    n = q.shape[0]
    jac = ca.jacobian(ca.vec(M), q)  # column k is vec(dM/dq_k), column-major
    dM = [ca.reshape(jac[:, k], n, n) for k in range(n)]
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(
                (0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * dq[k] for k in range(n)),
                ca.SX(0),
            )
    return C


def build_lagrange(
    n: int, friction: Friction = "sign", friction_velocity: float = 1e-3
) -> RobotModel:
    """Build the n-link Euler–Lagrange planar arm (model name ``"lagrange"``)."""
    q, dq, theta, p = symbols(n)
    m, l_, lc, inertia, g = p["m"], p["l"], p["lc"], p["I"], p["g"]
    phi = ca.SX(0)
    dphi = ca.SX(0)
    joint = ca.SX.zeros(2, 1)
    T = ca.SX(0)
    V = ca.SX(0)
    for i in range(n):
        phi = phi + q[i]
        dphi = dphi + dq[i]
        axis = ca.vertcat(ca.cos(phi), ca.sin(phi))
        com = joint + lc[i] * axis
        v = ca.jtimes(com, q, dq)
        T = T + 0.5 * m[i] * ca.dot(v, v) + 0.5 * inertia[i] * dphi**2
        V = V + m[i] * g * com[1]
        joint = joint + l_[i] * axis
    M = ca.simplify(ca.hessian(T, dq)[0])
    G = ca.gradient(V, q)
    C = christoffel_coriolis(M, q, dq)
    # C dq for the dynamics by AD: the Christoffel form gives C dq = Mdot dq - dT/dq,
    # with Mdot a directional derivative, cheaper than n^2 sums of n terms
    Cdq = ca.mtimes(ca.jtimes(M, q, dq), dq) - ca.gradient(T, q)
    f = friction_expr(dq, p["Fc"], p["Fv"], friction, friction_velocity)
    return assemble(
        "lagrange", q, dq, theta, M, C, G, f, friction, friction_velocity, energy=(T, V), Cdq=Cdq
    )
