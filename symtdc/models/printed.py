"""Eq. (48) of the paper exactly as printed: a 2-link arm with misprinted entries.

Kept on purpose (docs/models.md): the paper's figures were most likely made with it, and
the model check must find its misprints (M12 = M21, C12, G1) on its own.
"""

from __future__ import annotations

import casadi as ca

from symtdc.models.base import Friction, RobotModel, assemble, friction_expr, symbols


def build_printed(friction: Friction = "sign", friction_velocity: float = 1e-3) -> RobotModel:
    """Build eq. (48) as printed (model name ``"printed"``, n = 2).

    Only m, l, g, Fc and Fv are used; lc and I have no place in eq. (48).
    """
    q, dq, theta, p = symbols(2)
    m1, m2 = p["m"][0], p["m"][1]
    l1, l2 = p["l"][0], p["l"][1]
    g = p["g"]
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    c12 = ca.cos(q[0] + q[1])
    M = ca.SX.zeros(2, 2)
    M[0, 0] = (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2
    M[0, 1] = m2 * l2**2 * c2  # as printed
    M[1, 0] = m2 * l2**2 * c2  # as printed
    M[1, 1] = m2 * l2**2
    C = ca.SX.zeros(2, 2)
    C[0, 0] = -m2 * l1 * l2 * dq[1] * s2
    C[0, 1] = -m2 * l1 * l2 * dq[0] * dq[1] * s2  # as printed
    C[1, 0] = m2 * l1 * l2 * dq[0] * s2
    G = ca.vertcat(
        ((m1 + m2) * l1 * ca.cos(q[1]) + m2 * l2 * c12) * g,  # cos q2 as printed
        m2 * l2 * c12 * g,
    )
    f = friction_expr(dq, p["Fc"], p["Fv"], friction, friction_velocity)
    return assemble("printed", q, dq, theta, M, C, G, f, friction, friction_velocity)
