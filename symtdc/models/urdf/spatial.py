"""Spatial (6-D) algebra on CasADi SX, in the conventions of Pinocchio.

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

from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtdc.models.urdf.tree import skew_np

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
