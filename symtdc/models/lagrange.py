"""The n-link planar serial arm derived by Euler–Lagrange, in closed form.

Angles follow the paper: q1 from the horizontal, q_i (i > 1) relative to link i-1. Link i
has mass m_i at distance lc_i from joint i along the link (lc = l: point mass at the link
end, the default) and inertia I_i about its centre of mass.

The energies are written in the absolute angles phi_a = q_1 + ... + q_a, whose rates are
dphi = S dq with S the lower-triangular matrix of ones. Link k's centre of mass moves with
velocity sum_{a <= k} r_ka dphi_a (-sin phi_a, cos phi_a), r_ka = l_a for a < k and lc_k
for a = k, so

    T = 1/2 dphi^T Mphi dphi,   Mphi_ab = W_ab cos(phi_a - phi_b) + I_a [a = b],
    W_ab = sum_{k >= max(a, b)} m_k r_ka r_kb,
    V = g sum_k m_k (sum_{a < k} l_a sin phi_a + lc_k sin phi_k).

The Euler–Lagrange equations in phi have the bias terms

    hphi_a = sum_b W_ab sin(phi_a - phi_b) dphi_b^2,   Gphi_a = g cos phi_a sum_{k >= a} m_k r_ka,

and the generalized forces transform with S^T, so with q:

    M = S^T Mphi S,   C(q, dq) dq = S^T hphi,   G = S^T Gphi,

where (S^T X S)_ij = sum_{a >= i, b >= j} X_ab, summed from the last link inward (O(n^2)).
The cosines and sines come from one sin/cos pair per joint angle q_a (gcc merges each pair
into one sincos call) and the angle-addition formulas for phi_a and phi_a - phi_b,
instead of a Hessian of T with its sin^2 + cos^2 left unsimplified. W_ab is l_a beta_b for
a < b and the sum over k in Gphi_a is beta_a (symtdc.models.chain.chain_parameters), so
the parameter-only products are O(n^2); they are the same expressions in every
evaluation, so the closed-loop step's common-subexpression pass computes them once per
sample (once per call where the plant is split).

Forward dynamics are solved in phi: M ddq + S^T (hphi + Gphi) + f = tau with M = S^T Mphi S
is, since S is invertible, Mphi ddphi = S^-T (tau - f) - hphi - Gphi, ddphi = S ddq, where
S^-T and S^-1 are first differences. So fd solves with Mphi (the same size as M, positive
definite as the kinetic energy in phi) and never forms M's suffix sums or those of C dq
and G: below RECURSION_LINKS links by the dense LDL^T of Mphi (ldl_solve), from there by
the O(n) recursion of symtdc.models.chain, which Mphi's semiseparable structure allows
(docs/models.md, "Forward dynamics", says why and where the two cross).

The matrix C(q, dq), used by the model checks only, comes from the Christoffel symbols of
M (C_ij = sum_k c_ijk dq_k, c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)).
"""

from __future__ import annotations

import casadi as ca

from symtdc.models.base import (
    Friction,
    RobotModel,
    assemble,
    friction_expr,
    ldl_solve,
    symbols,
)
from symtdc.models.chain import chain_forward_dynamics, chain_parameters

#: from this many links forward dynamics use the O(n) recursion of
#: :mod:`symtdc.models.chain` instead of the dense LDL^T of Mphi (docs/models.md)
RECURSION_LINKS = 8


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


def _trig(q: ca.SX) -> tuple[dict, dict]:
    """cos and sin of phi_a - phi_b = q_{b+1} + ... + q_a for a > b, keyed (a, b), and of
    phi_a itself, keyed (a, -1): one sin/cos pair per joint angle, the rest by angle
    addition, phi_a - phi_b = (phi_{a-1} - phi_b) + q_a."""
    n = q.shape[0]
    cq = [ca.cos(q[a]) for a in range(n)]
    sq = [ca.sin(q[a]) for a in range(n)]
    c: dict = {}
    s: dict = {}
    for b in range(-1, n - 1):
        c[b + 1, b], s[b + 1, b] = cq[b + 1], sq[b + 1]
        for a in range(b + 2, n):
            c[a, b] = c[a - 1, b] * cq[a] - s[a - 1, b] * sq[a]
            s[a, b] = s[a - 1, b] * cq[a] + c[a - 1, b] * sq[a]
    return c, s


def _suffix(x: list[ca.SX]) -> list[ca.SX]:
    """(S^T x)_i = sum_{a >= i} x_a."""
    out = list(x)
    for i in reversed(range(len(x) - 1)):
        out[i] = out[i] + out[i + 1]
    return out


def build_lagrange(
    n: int, friction: Friction = "sign", friction_velocity: float = 1e-3
) -> RobotModel:
    """Build the n-link Euler–Lagrange planar arm (model name ``"lagrange"``)."""
    q, dq, theta, p = symbols(n)
    m, l_, lc, inertia, g = p["m"], p["l"], p["lc"], p["I"], p["g"]

    # W_ab = sum_{k >= max(a, b)} m_k r_ka r_kb is l_a beta_b for a < b
    # (symtdc.models.chain): O(n^2) parameter products instead of O(n^3)
    beta, w = chain_parameters(m, l_, lc)
    W = [[ca.SX(0)] * n for _ in range(n)]
    for a in range(n):
        W[a][a] = w[a]
        for b in range(a + 1, n):
            W[a][b] = W[b][a] = l_[a] * beta[b]
    c, s = _trig(q)

    def cos_ab(a: int, b: int) -> ca.SX:
        return ca.SX(1) if a == b else c[max(a, b), min(a, b)]

    Mphi = [[W[a][b] * cos_ab(a, b) + (inertia[a] if a == b else 0) for b in range(n)]
            for a in range(n)]  # fmt: skip
    # M_ij = sum_{a >= i, b >= j} Mphi_ab: suffix sums over a, then over b
    rows = [_suffix([Mphi[a][b] for a in range(n)]) for b in range(n)]  # rows[b][i]
    M = ca.SX.zeros(n, n)
    for i in range(n):
        col = _suffix([rows[b][i] for b in range(n)])
        for j in range(i, n):
            M[i, j] = col[j]
            M[j, i] = col[j]
    dphi = ca.cumsum(dq)
    dphi2 = [dphi[b] ** 2 for b in range(n)]
    # W_ab sin(phi_a - phi_b) is antisymmetric in (a, b): one product serves both terms
    hphi: list[ca.SX] = [ca.SX(0)] * n
    for a in range(1, n):
        for b in range(a):
            t = W[a][b] * s[a, b]
            hphi[a] = hphi[a] + t * dphi2[b]
            hphi[b] = hphi[b] - t * dphi2[a]
    Cdq = ca.vertcat(*_suffix(hphi))
    phi = ca.cumsum(q)
    Gphi = [c[a, -1] * (g * beta[a]) for a in range(n)]
    G = ca.vertcat(*_suffix(Gphi))
    f = friction_expr(dq, p["Fc"], p["Fv"], friction, friction_velocity)

    def solve(tau: ca.SX) -> ca.SX:
        # M ddq = S^T (Mphi S ddq + hphi + Gphi) + f = tau, so Mphi ddphi = S^-T (tau - f)
        # - hphi - Gphi with ddphi = S ddq: the LDL^T of Mphi and first differences,
        # instead of forming M's suffix sums and factorising M; from RECURSION_LINKS
        # links the O(n) recursion of symtdc.models.chain instead
        Q = tau - f
        if n >= RECURSION_LINKS:
            cphi = [c[a, -1] for a in range(n)]
            sphi = [s[a, -1] for a in range(n)]
            d = [w[a] + inertia[a] for a in range(n)]
            return chain_forward_dynamics(cphi, sphi, dq, Q, l_, beta, d, g)
        rhs = [Q[a] - (Q[a + 1] if a + 1 < n else 0) - hphi[a] - Gphi[a] for a in range(n)]
        Mp = ca.SX(n, n)
        for a in range(n):
            for b in range(n):
                Mp[a, b] = Mphi[a][b]
        ddphi = ldl_solve(Mp, ca.vertcat(*rhs))
        return ca.vertcat(*(ddphi[a] - (ddphi[a - 1] if a > 0 else 0) for a in range(n)))

    T = 0.5 * ca.dot(dq, ca.mtimes(M, dq))
    V = sum(
        (m[k] * g * (sum((l_[a] * ca.sin(phi[a]) for a in range(k)), ca.SX(0))
                     + lc[k] * ca.sin(phi[k])) for k in range(n)),
        ca.SX(0),
    )  # fmt: skip
    C = christoffel_coriolis(M, q, dq)
    return assemble(
        "lagrange", q, dq, theta, M, C, G, f, friction, friction_velocity,
        energy=(T, V), Cdq=Cdq, solve=solve,
    )  # fmt: skip
