"""Recursive rigid-body dynamics on a :class:`KinematicTree`, as CasADi SX expressions.

Each algorithm runs in the joint frames (local coordinates), as Pinocchio does, and
follows Featherstone, *Rigid Body Dynamics Algorithms* (2008):

* :func:`rnea` — recursive Newton–Euler, inverse dynamics, Table 5.1; with ddq = 0 it
  gives the bias C(q, dq) dq + G(q), with dq = ddq = 0 the gravity torque G(q);
* :func:`crba` — composite-rigid-body algorithm, M(q), Table 6.2;
* :func:`aba` — articulated-body algorithm, forward dynamics, Table 7.1.

Gravity enters as a base acceleration a_0 = -g (Featherstone §5.3). The cost of each is
linear in the number of joints (CRBA: linear per entry of M, quadratic in all).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtdc.models.urdf.spatial import (
    Inertia,
    Transform,
    force_cross,
    joint_transform,
    motion_cross,
    sym_congruence,
    symmetrise_upper,
)
from symtdc.models.urdf.tree import KinematicTree


@dataclass(frozen=True)
class Body:
    """Symbolic rigid inertia of one body in its joint frame: m, h = m c, I about origin."""

    m: ca.SX
    h: ca.SX
    Io: ca.SX

    def times(self, v: ca.SX, w: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Spatial force I (v; w): (m v - h x w, I_o w + h x v)."""
        return self.m * v - ca.cross(self.h, w), ca.mtimes(self.Io, w) + ca.cross(self.h, v)

    def spatial(self) -> Inertia:
        """The 6x6 block form."""
        return Inertia.rigid(self.m, self.h, self.Io)


def body_act(X: Transform, b: Body) -> Body:
    """A rigid inertia moved from child to parent coordinates (10 parameters kept)."""
    h = X.rot(b.h)
    Io = b.Io if X.R is None else sym_congruence(X.R, b.Io)
    if X.p is None:
        return Body(b.m, h, Io)
    P, H = ca.skew(X.p), ca.skew(h)
    K = -ca.mtimes(H, P) - 0.5 * b.m * ca.mtimes(P, P)
    return Body(b.m, h + b.m * X.p, symmetrise_upper(Io + K + K.T))


@dataclass(frozen=True)
class Link:
    """The transform parent <- child of one joint: constant placement, then joint motion."""

    place: Transform
    joint: Transform

    def inv_motion(self, v: ca.SX, w: ca.SX) -> tuple[ca.SX, ca.SX]:
        return self.joint.inv_motion(*self.place.inv_motion(v, w))

    def act_force(self, f: ca.SX, n: ca.SX) -> tuple[ca.SX, ca.SX]:
        return self.place.act_force(*self.joint.act_force(f, n))

    def act_inertia(self, I: Inertia) -> Inertia:
        return self.place.act_inertia(self.joint.act_inertia(I))

    def act_body(self, b: Body) -> Body:
        return body_act(self.place, body_act(self.joint, b))


def links(tree: KinematicTree, q: ca.SX) -> list[Link]:
    """The parent <- child transform of every joint at q."""
    return [
        Link(Transform.constant(j.R, j.p), joint_transform(j.kind, j.axis, q[i]))
        for i, j in enumerate(tree.joints)
    ]


def _split(S: np.ndarray) -> tuple[ca.SX, ca.SX]:
    return ca.SX(ca.DM(S[:3])), ca.SX(ca.DM(S[3:]))


def _dot(S: np.ndarray, f: ca.SX, n: ca.SX) -> ca.SX:
    """S^T (f; n) for a constant motion subspace S."""
    return ca.dot(ca.DM(S[:3]), f) + ca.dot(ca.DM(S[3:]), n)


def base_acceleration(gravity: ca.SX, direction: np.ndarray) -> tuple[ca.SX, ca.SX]:
    """a_0 = -g as a spatial motion (linear; angular)."""
    return -gravity * ca.SX(ca.DM(direction)), ca.SX.zeros(3)


def rnea(
    tree: KinematicTree,
    L: Sequence[Link],
    bodies: Sequence[Body],
    dq: ca.SX | None,
    ddq: ca.SX | None,
    a0: tuple[ca.SX, ca.SX],
) -> ca.SX:
    """Joint forces tau = M ddq + C dq + G (``dq``/``ddq`` None for zero)."""
    n = tree.n
    z3 = ca.SX.zeros(3)
    vel: list[tuple[ca.SX, ca.SX]] = []
    acc: list[tuple[ca.SX, ca.SX]] = []
    force: list[tuple[ca.SX, ca.SX]] = []
    for i, jt in enumerate(tree.joints):
        sv, sw = _split(jt.S)
        vp, ap = (vel[jt.parent], acc[jt.parent]) if jt.parent >= 0 else ((z3, z3), a0)
        v, w = L[i].inv_motion(*vp)
        a, aw = L[i].inv_motion(*ap)
        if dq is not None:
            jv, jw = sv * dq[i], sw * dq[i]
            cv, cw = motion_cross(v, w, jv, jw)
            v, w = v + jv, w + jw
            a, aw = a + cv, aw + cw
        if ddq is not None:
            a, aw = a + sv * ddq[i], aw + sw * ddq[i]
        vel.append((v, w))
        acc.append((a, aw))
        f, nn = bodies[i].times(a, aw)
        if dq is not None:
            hv = bodies[i].times(v, w)
            bf, bn = force_cross(v, w, *hv)
            f, nn = f + bf, nn + bn
        force.append((f, nn))
    tau: list[ca.SX] = [ca.SX(0)] * n
    for i in reversed(range(n)):
        jt = tree.joints[i]
        tau[i] = _dot(jt.S, *force[i])
        if jt.parent >= 0:
            pf, pn = L[i].act_force(*force[i])
            f0, n0 = force[jt.parent]
            force[jt.parent] = (f0 + pf, n0 + pn)
    return ca.vertcat(*tau)


def crba(tree: KinematicTree, L: Sequence[Link], bodies: Sequence[Body]) -> ca.SX:
    """Joint-space inertia matrix M(q) by composite rigid bodies (symmetric by build)."""
    n = tree.n
    comp = list(bodies)
    M = ca.SX(n, n)
    for i in reversed(range(n)):
        jt = tree.joints[i]
        sv, sw = _split(jt.S)
        f, nn = comp[i].times(sv, sw)
        M[i, i] = _dot(jt.S, f, nn)
        j = i
        while tree.joints[j].parent >= 0:
            f, nn = L[j].act_force(f, nn)
            j = tree.joints[j].parent
            M[i, j] = M[j, i] = _dot(tree.joints[j].S, f, nn)
        if jt.parent >= 0:
            moved = L[i].act_body(comp[i])
            p = comp[jt.parent]
            comp[jt.parent] = Body(p.m + moved.m, p.h + moved.h, p.Io + moved.Io)
    return ca.densify(M)


def aba(
    tree: KinematicTree,
    L: Sequence[Link],
    bodies: Sequence[Body],
    dq: ca.SX,
    tau: ca.SX,
    a0: tuple[ca.SX, ca.SX],
) -> ca.SX:
    """Forward dynamics ddq = M^{-1} (tau - C dq - G) by articulated bodies."""
    n = tree.n
    z3 = ca.SX.zeros(3)
    vel: list[tuple[ca.SX, ca.SX]] = []
    bias_acc: list[tuple[ca.SX, ca.SX]] = []
    IA: list[Inertia] = []
    pA: list[tuple[ca.SX, ca.SX]] = []
    for i, jt in enumerate(tree.joints):
        sv, sw = _split(jt.S)
        vp = vel[jt.parent] if jt.parent >= 0 else (z3, z3)
        v, w = L[i].inv_motion(*vp)
        jv, jw = sv * dq[i], sw * dq[i]
        bias_acc.append(motion_cross(v, w, jv, jw))
        v, w = v + jv, w + jw
        vel.append((v, w))
        IA.append(bodies[i].spatial())
        pA.append(force_cross(v, w, *bodies[i].times(v, w)))
    U: list[tuple[ca.SX, ca.SX]] = [(z3, z3)] * n
    Dinv: list[ca.SX] = [ca.SX(0)] * n
    u: list[ca.SX] = [ca.SX(0)] * n
    for i in reversed(range(n)):
        jt = tree.joints[i]
        U[i] = IA[i].column(jt.S)
        Dinv[i] = 1 / _dot(jt.S, *U[i])
        u[i] = tau[i] - _dot(jt.S, *pA[i])
        if jt.parent >= 0:
            Ia = IA[i].minus_outer(U[i], Dinv[i])
            cv, cw = bias_acc[i]
            gf, gn = Ia.times(cv, cw)
            k = u[i] * Dinv[i]
            pa = (pA[i][0] + gf + U[i][0] * k, pA[i][1] + gn + U[i][1] * k)
            IA[jt.parent] = IA[jt.parent] + L[i].act_inertia(Ia)
            ff, fn = L[i].act_force(*pa)
            pA[jt.parent] = (pA[jt.parent][0] + ff, pA[jt.parent][1] + fn)
    acc: list[tuple[ca.SX, ca.SX]] = []
    ddq: list[ca.SX] = [ca.SX(0)] * n
    for i, jt in enumerate(tree.joints):
        sv, sw = _split(jt.S)
        ap = acc[jt.parent] if jt.parent >= 0 else a0
        a, aw = L[i].inv_motion(*ap)
        a, aw = a + bias_acc[i][0], aw + bias_acc[i][1]
        ddq[i] = (u[i] - ca.dot(U[i][0], a) - ca.dot(U[i][1], aw)) * Dinv[i]
        acc.append((a + sv * ddq[i], aw + sw * ddq[i]))
    return ca.vertcat(*ddq)
