"""Independent numeric robot dynamics written for the tests (numpy only, no CasADi).

The n-link arm is written from link Jacobians (M = sum m J^T J + I Jw^T Jw, G from the
centre-of-mass heights), not from energies, and C from central finite differences of M,
so it shares no code path with symtdc.models.lagrange.
"""

from __future__ import annotations

import numpy as np


def two_link_consistent(q, dq, m=(0.5, 0.5), l=(1.0, 0.8), g=9.8, Fc=(0.02, 0.02)):
    """The Euler–Lagrange 2-link point-mass arm: the consistent column of docs/models.md,
    "Errata of eq. (48)"."""
    m1, m2 = m
    l1, l2 = l
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    h = m2 * l1 * l2 * s2
    M = np.array(
        [
            [
                (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2,
                m2 * l2**2 + m2 * l1 * l2 * c2,
            ],
            [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2],
        ]
    )
    C = np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])
    G = g * np.array(
        [
            (m1 + m2) * l1 * np.cos(q[0]) + m2 * l2 * np.cos(q[0] + q[1]),
            m2 * l2 * np.cos(q[0] + q[1]),
        ]
    )
    f = np.asarray(Fc) * np.sign(dq)
    return M, C, G, f


def two_link_printed(q, dq, m=(0.5, 0.5), l=(1.0, 0.8), g=9.8, Fc=(0.02, 0.02)):
    """Eq. (48) as printed, typed again from the paper."""
    m1, m2 = m
    l1, l2 = l
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array(
        [
            [(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2, m2 * l2**2 * c2],
            [m2 * l2**2 * c2, m2 * l2**2],
        ]
    )
    C = np.array(
        [
            [-m2 * l1 * l2 * dq[1] * s2, -m2 * l1 * l2 * dq[0] * dq[1] * s2],
            [m2 * l1 * l2 * dq[0] * s2, 0.0],
        ]
    )
    G = g * np.array(
        [
            (m1 + m2) * l1 * np.cos(q[1]) + m2 * l2 * np.cos(q[0] + q[1]),
            m2 * l2 * np.cos(q[0] + q[1]),
        ]
    )
    f = np.asarray(Fc) * np.sign(dq)
    return M, C, G, f


def n_link_M_G(q, m, l, lc, inertia, g):
    """M(q) and G(q) of the n-link planar arm from link Jacobians."""
    n = len(q)
    phi = np.cumsum(q)
    M = np.zeros((n, n))
    G = np.zeros(n)
    for i in range(n):
        J = np.zeros((2, n))
        for j in range(i + 1):
            # d com_i / d q_j: every link k >= j up to i rotates with q_j
            for k in range(j, i):
                J[:, j] += l[k] * np.array([-np.sin(phi[k]), np.cos(phi[k])])
            J[:, j] += lc[i] * np.array([-np.sin(phi[i]), np.cos(phi[i])])
        Jw = np.array([1.0 if j <= i else 0.0 for j in range(n)])
        M += m[i] * J.T @ J + inertia[i] * np.outer(Jw, Jw)
        G += m[i] * g * J[1, :]
    return M, G


def n_link_C(q, dq, m, l, lc, inertia, eps=1e-6):
    """Christoffel Coriolis matrix from central differences of M."""
    n = len(q)
    dM = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = eps
        Mp, _ = n_link_M_G(q + e, m, l, lc, inertia, 0.0)
        Mm, _ = n_link_M_G(q - e, m, l, lc, inertia, 0.0)
        dM.append((Mp - Mm) / (2 * eps))
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * dq[k] for k in range(n))
    return C


def n_link_bias(q, dq, m, l, lc, g):
    """C(q, dq) dq + G(q) of the n-link planar arm from the centre-of-mass accelerations:
    with ddq = 0 each centre of mass accelerates by a_i = dJ_i/dt dq = -sum_{k<=i}
    r_ik dphi_k^2 (cos phi_k, sin phi_k), the link's angular acceleration is zero, so
    the bias is sum_i m_i J_i^T a_i + G (no finite differences: exact to rounding)."""
    n = len(q)
    phi, dphi = np.cumsum(q), np.cumsum(dq)
    _, G = n_link_M_G(q, m, l, lc, np.zeros(n), g)
    b = np.array(G, dtype=float)
    for i in range(n):
        r = [l[k] if k < i else lc[i] for k in range(i + 1)]
        e = [np.array([np.cos(phi[k]), np.sin(phi[k])]) for k in range(i + 1)]
        a = -sum(r[k] * dphi[k] ** 2 * e[k] for k in range(i + 1))
        J = np.zeros((2, n))
        for j in range(i + 1):
            for k in range(j, i + 1):
                J[:, j] += r[k] * np.array([-np.sin(phi[k]), np.cos(phi[k])])
        b += m[i] * J.T @ a
    return b
