"""Forward dynamics of the planar revolute chain in O(n) operations.

In the absolute angles phi_a = q_1 + ... + q_a (:mod:`symtdc.models.lagrange`) the mass
matrix of the planar arm is, for a < b (0-based),

    Mphi_ab = l_a beta_b (e_a . e_b),   e_a = (cos phi_a, sin phi_a),
    beta_b = m_b lc_b + l_b mu_{b+1},   mu_k = sum_{j >= k} m_j,

and Mphi_aa = d_a = m_a lc_a^2 + l_a^2 mu_{a+1} + I_a: each entry above the diagonal is
the dot product of u_a = l_a e_a, a vector of its row, and v_b = beta_b e_b, one of its
column (a semiseparable matrix of generator rank 2). Its LDL^T has L_ij = v_i . w_j
(i > j), so the factorisation and both triangular solves are recursions over the links
with a 2 x 2 symmetric matrix and 2-vectors for state. With P = sum_{k<j} D_k w_k w_k^T,
z = sum_{k<j} y_k w_k and zeta = sum_{k>j} x_k v_k:

    D_j = d_j - v_j . P v_j,   g_j = u_j - P v_j,   w_j = g_j / D_j,   P += g_j w_j^T
    y_j = b_j - v_j . z,       z += y_j w_j                          (L y = b)
    x_j = y_j / D_j - w_j . zeta,   zeta += x_j v_j, from the tip    (D L^T x = y)

These are the D_j and L_ij of the dense factorisation, each sum over the other links
gathered as it goes. The code carries -P, -z and rho_j = -1 / D_j, so each link costs one
division and the signs fold into additions (as :func:`symtdc.models.base.ldl_solve`).

The bias terms have the same structure. With the prefix sums X_a = sum_{b<a} l_b
dphi_b^2 e_b and the suffix sums Y_a = sum_{b>a} beta_b dphi_b^2 e_b,

    hphi_a = sum_b W_ab sin(phi_a - phi_b) dphi_b^2 = e_a x (beta_a X_a + l_a Y_a),
    Gphi_a = g beta_a cos phi_a,

with (c, s) x (X, Y) = s X - c Y. The right-hand side is S^-T (tau - f) - hphi - Gphi and
ddq = S^-1 ddphi, first differences (docs/models.md, "Forward dynamics").

Cost per evaluation: about 65 operations per link and n divisions, given cos phi_a and
sin phi_a (the model forms them from one sin/cos pair per joint angle q_a by angle
addition; the library's sine is cheaper for q_a than for the larger phi_a). Its chain of
dependent operations is longer than the dense LDL^T's (about 65 cycles per link against
26 per pivot), so the dense solve is faster while its n^3 / 6 operations are few; the
model uses this recursion from :data:`symtdc.models.lagrange.RECURSION_LINKS` links.
"""

from __future__ import annotations

import casadi as ca


def chain_parameters(m: ca.SX, l_: ca.SX, lc: ca.SX) -> tuple[list[ca.SX], list[ca.SX]]:
    """beta_a = m_a lc_a + l_a mu_{a+1} and w_a = m_a lc_a^2 + l_a^2 mu_{a+1}, with
    mu_k = sum_{j >= k} m_j (mu_n = 0): the scale of the column generators (also the
    first mass moment of links a..n about joint a) and W_aa, so d_a = w_a + I_a."""
    n = m.shape[0]
    beta: list[ca.SX] = [ca.SX(0)] * n
    w: list[ca.SX] = [ca.SX(0)] * n
    mu = ca.SX(0)  # mass of the links beyond a
    for a in reversed(range(n)):
        beta[a] = m[a] * lc[a] + l_[a] * mu
        w[a] = m[a] * lc[a] * lc[a] + l_[a] * l_[a] * mu
        mu = mu + m[a]
    return beta, w


def chain_forward_dynamics(
    c: list[ca.SX],
    s: list[ca.SX],
    dq: ca.SX,
    Q: ca.SX,
    l_: ca.SX,
    beta: list[ca.SX],
    d: list[ca.SX],
    g: ca.SX,
) -> ca.SX:
    """ddq of the planar chain under the joint forces ``Q`` (tau - f(dq)), in O(n).

    Parameters
    ----------
    c, s
        cos phi_a and sin phi_a of the absolute angles phi_a = q_1 + ... + q_a.
    dq
        Joint rates (q_1 from the horizontal, the others relative, as the paper).
    Q
        Generalized forces in q: tau minus friction.
    l_, beta, d
        Link lengths, beta of :func:`chain_parameters` and the diagonal d_a = w_a + I_a.
    g
        Gravity.

    Returns
    -------
    casadi.SX
        ddq, n x 1.
    """
    n = dq.shape[0]
    dphi = ca.cumsum(dq)
    zero = (ca.SX(0), ca.SX(0))
    # prefix sums X (links before a) and suffix sums Y (links after a) of the bias;
    # (l dphi) dphi instead of l dphi^2: a product, not a call of CasADi's sq
    X: list[tuple[ca.SX, ca.SX]] = [zero] * n
    Y: list[tuple[ca.SX, ca.SX]] = [zero] * n
    for a in range(1, n):
        k = (l_[a - 1] * dphi[a - 1]) * dphi[a - 1]
        X[a] = (X[a - 1][0] + k * c[a - 1], X[a - 1][1] + k * s[a - 1])
    for a in reversed(range(n - 1)):
        k = (beta[a + 1] * dphi[a + 1]) * dphi[a + 1]
        Y[a] = (Y[a + 1][0] + k * c[a + 1], Y[a + 1][1] + k * s[a + 1])
    b = []
    for a in range(n):
        hc = beta[a] * X[a][0] + l_[a] * Y[a][0]
        hs = beta[a] * X[a][1] + l_[a] * Y[a][1]
        hphi = s[a] * hc - c[a] * hs
        b.append(Q[a] - (Q[a + 1] if a + 1 < n else 0) - hphi - (g * beta[a]) * c[a])
    # LDL^T through the generators, with L y = b on the way: P = -(sum D w w^T),
    # z = -(sum y w), om_j = -w_j, rho_j = -1 / D_j
    P = (ca.SX(0), ca.SX(0), ca.SX(0))  # entries 11, 12, 22
    z = zero
    rho: list[ca.SX] = []
    om: list[tuple[ca.SX, ca.SX]] = []
    y: list[ca.SX] = []
    v: list[tuple[ca.SX, ca.SX]] = []
    for j in range(n):
        vj = (beta[j] * c[j], beta[j] * s[j])
        p = (P[0] * vj[0] + P[1] * vj[1], P[1] * vj[0] + P[2] * vj[1])
        r = -1 / (d[j] + (vj[0] * p[0] + vj[1] * p[1]))
        gj = (l_[j] * c[j] + p[0], l_[j] * s[j] + p[1])
        w = (gj[0] * r, gj[1] * r)
        yj = b[j] + (vj[0] * z[0] + vj[1] * z[1])
        if j + 1 < n:
            P = (P[0] + gj[0] * w[0], P[1] + gj[0] * w[1], P[2] + gj[1] * w[1])
            z = (z[0] + yj * w[0], z[1] + yj * w[1])
        rho.append(r)
        om.append(w)
        y.append(yj)
        v.append(vj)
    # D L^T x = y from the tip: x_j = y_j / D_j - w_j . zeta
    x: list[ca.SX] = [ca.SX(0)] * n
    zeta = zero
    for j in reversed(range(n)):
        x[j] = (om[j][0] * zeta[0] + om[j][1] * zeta[1]) - y[j] * rho[j]
        if j > 0:
            zeta = (zeta[0] + x[j] * v[j][0], zeta[1] + x[j] * v[j][1])
    return ca.vertcat(*(x[a] - (x[a - 1] if a > 0 else 0) for a in range(n)))
