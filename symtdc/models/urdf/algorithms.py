"""Recursive rigid-body dynamics on a :class:`KinematicTree`, as CasADi SX expressions,
on the spatial (6-D) algebra below, in the conventions of Pinocchio.

Each algorithm runs in the joint frames (local coordinates), as Pinocchio does, and
follows Featherstone, *Rigid Body Dynamics Algorithms* (2008):

* :func:`rnea` — recursive Newton–Euler, inverse dynamics, Table 5.1; with ddq = 0 it
  gives the bias C(q, dq) dq + G(q), with dq = ddq = 0 the gravity torque G(q);
* :func:`crba` — composite-rigid-body algorithm, M(q), Table 6.2;
* :func:`aba` — articulated-body algorithm, forward dynamics, Table 7.1.

Gravity enters as a base acceleration a_0 = -g (Featherstone §5.3). The cost of each is
linear in the number of joints (CRBA: linear per entry of M, quadratic in all).

Motion vectors are (v; w), force vectors (f; n), linear part first. A transform
X = (R, p) maps coordinates of a child frame to its parent: x_parent = R x_child + p.
Featherstone, *Rigid Body Dynamics Algorithms* (2008), ch. 2, gives the operators:

* motion:  X.act(v, w)     = (R v + p x R w, R w)
* inverse: X.act_inv(v, w) = (R^T (v - p x w), R^T w)
* force:   X.act(f, n)     = (R f, R n + p x R f)
* cross products v x m (motion) and v x* f (force), eq. (2.31)-(2.32).

Spatial inertias are stored as three 3x3 blocks of the 6x6 matrix
[[A, B], [B^T, C]] acting on (v; w): a rigid body has A = m 1, B = -[h]x, C = I_o
(h = m c, I_o about the frame origin). Numeric rotations and translations are CasADi
constants, so products with their zeros and ones fold away as the graph is built.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtdc.models.urdf.tree import Frame, KinematicTree, skew_np

Vec = ca.SX  # 3x1
Mat = ca.SX  # 3x3


def sym_congruence(R: Mat, S: Mat) -> Mat:
    """R S R^T for symmetric S, computing the upper triangle only."""
    T = ca.mtimes(R, S)
    out = ca.SX(3, 3)
    for i in range(3):
        for j in range(i, 3):
            e = T[i, 0] * R[j, 0] + T[i, 1] * R[j, 1] + T[i, 2] * R[j, 2]
            out[i, j] = e
            if i != j:
                out[j, i] = e
    return out


def symmetrise_upper(S: Mat) -> Mat:
    """The symmetric matrix with the upper triangle of S."""
    out = ca.SX(S.shape[0], S.shape[1])
    for i in range(S.shape[0]):
        for j in range(i, S.shape[1]):
            out[i, j] = S[i, j]
            out[j, i] = S[i, j]
    return out


@dataclass(frozen=True)
class Inertia:
    """A symmetric spatial inertia in blocks A (sym), B, C (sym); see the module docstring."""

    A: Mat
    B: Mat
    C: Mat

    @classmethod
    def rigid(cls, m: ca.SX, h: Vec, Io: Mat) -> Inertia:
        """The inertia of a rigid body from mass, first moment and I about the origin."""
        return cls(m * ca.SX.eye(3), -ca.skew(h), Io)

    def __add__(self, other: Inertia) -> Inertia:
        return Inertia(self.A + other.A, self.B + other.B, self.C + other.C)

    def times(self, v: Vec, w: Vec) -> tuple[Vec, Vec]:
        """The force I (v; w)."""
        return ca.mtimes(self.A, v) + ca.mtimes(self.B, w), ca.mtimes(self.B.T, v) + ca.mtimes(
            self.C, w
        )

    def column(self, S: np.ndarray) -> tuple[Vec, Vec]:
        """I S for a constant motion vector S (the joint's subspace)."""
        return self.times(ca.SX(ca.DM(S[:3])), ca.SX(ca.DM(S[3:])))

    def minus_outer(self, U: tuple[Vec, Vec], Dinv: ca.SX) -> Inertia:
        """I - U U^T / D for a force U = (Uf; Un), symmetric upper triangles only."""
        uf, un = U

        def outer(a: Vec, b: Vec, symmetric: bool) -> Mat:
            out = ca.SX(3, 3)
            for i in range(3):
                for j in range(3):
                    if symmetric and j < i:
                        out[i, j] = out[j, i]
                    else:
                        out[i, j] = a[i] * Dinv * b[j]
            return out

        return Inertia(
            self.A - outer(uf, uf, True),
            self.B - outer(uf, un, False),
            self.C - outer(un, un, True),
        )


@dataclass(frozen=True)
class Transform:
    """X = (R, p) from child to parent coordinates. ``R is None`` means the identity and
    ``p is None`` a zero translation, so the common cases cost nothing."""

    R: Mat | None
    p: Vec | None

    @classmethod
    def constant(cls, R: np.ndarray, p: np.ndarray) -> Transform:
        """A numeric placement (identity and zero detected exactly)."""
        Rn = None if np.array_equal(R, np.eye(3)) else ca.SX(ca.DM(R))
        pn = None if not np.any(p) else ca.SX(ca.DM(p))
        return cls(Rn, pn)

    def rot(self, x: Vec) -> Vec:
        return x if self.R is None else ca.mtimes(self.R, x)

    def rot_t(self, x: Vec) -> Vec:
        return x if self.R is None else ca.mtimes(self.R.T, x)

    def inv_motion(self, v: Vec, w: Vec) -> tuple[Vec, Vec]:
        """Motion from parent to child coordinates."""
        lin = v if self.p is None else v - ca.cross(self.p, w)
        return self.rot_t(lin), self.rot_t(w)

    def act_force(self, f: Vec, n: Vec) -> tuple[Vec, Vec]:
        """Force from child to parent coordinates."""
        rf, rn = self.rot(f), self.rot(n)
        return rf, (rn if self.p is None else rn + ca.cross(self.p, rf))

    def act_inertia(self, I: Inertia) -> Inertia:
        """X* I X^{-1}: a spatial inertia from child to parent coordinates."""
        A, B, C = I.A, I.B, I.C
        if self.R is not None:
            A = sym_congruence(self.R, A)
            B = ca.mtimes(ca.mtimes(self.R, B), self.R.T)
            C = sym_congruence(self.R, C)
        if self.p is None:
            return Inertia(A, B, C)
        P = ca.skew(self.p)
        AP = ca.mtimes(A, P)
        B2 = B - AP
        # C - [p] A [p] + [p] B - B^T [p], symmetric: build it from one product
        K = ca.mtimes(P, B) - ca.mtimes(P, AP) * 0.5
        C2 = symmetrise_upper(C + K + K.T)
        return Inertia(A, B2, C2)


def motion_cross(v: Vec, w: Vec, mv: Vec, mw: Vec) -> tuple[Vec, Vec]:
    """(v; w) x (mv; mw) for motion vectors."""
    return ca.cross(w, mv) + ca.cross(v, mw), ca.cross(w, mw)


def force_cross(v: Vec, w: Vec, f: Vec, n: Vec) -> tuple[Vec, Vec]:
    """(v; w) x* (f; n) for a force."""
    return ca.cross(w, f), ca.cross(w, n) + ca.cross(v, f)


def joint_transform(kind: str, axis: np.ndarray, q: ca.SX) -> Transform:
    """The joint's own motion at angle or displacement q about/along a constant axis."""
    a = np.asarray(axis, dtype=float)
    if kind == "prismatic":
        return Transform(None, ca.SX(ca.DM(a)) * q)
    c, s = ca.cos(q), ca.sin(q)
    k = int(np.argmax(np.abs(a)))
    if np.count_nonzero(a) == 1:  # rotation about a coordinate axis: sparse
        sg = float(np.sign(a[k]))
        i, j = [(1, 2), (2, 0), (0, 1)][k]
        R = ca.SX.eye(3)
        R[i, i] = c
        R[j, j] = c
        R[i, j] = -sg * s
        R[j, i] = sg * s
        return Transform(R, None)
    A = ca.SX(ca.DM(skew_np(a)))
    return Transform(ca.SX.eye(3) + s * A + (1 - c) * ca.mtimes(A, A), None)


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


def bodies_of(tree: KinematicTree, theta: dict[str, ca.SX], frame: Frame) -> list[Body]:
    """Constant bodies of the file plus the symbolic payload on ``frame``."""
    bodies = [
        Body(ca.SX(j.inertia.m), ca.SX(ca.DM(j.inertia.h)), ca.SX(ca.DM(j.inertia.Io)))
        for j in tree.joints
    ]
    mp, cp, I6 = theta["payload_m"], theta["payload_c"], theta["payload_I"]
    Ic = ca.vertcat(
        ca.horzcat(I6[0], I6[3], I6[4]),
        ca.horzcat(I6[3], I6[1], I6[5]),
        ca.horzcat(I6[4], I6[5], I6[2]),
    )
    C = ca.skew(cp)
    pay = Body(mp, mp * cp, Ic - mp * ca.mtimes(C, C))
    pay = body_act(Transform.constant(frame.R, frame.p), pay)
    b = bodies[frame.joint]
    bodies[frame.joint] = Body(b.m + pay.m, b.h + pay.h, b.Io + pay.Io)
    return bodies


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
