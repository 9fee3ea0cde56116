"""A :class:`~symtdc.models.base.RobotModel` from a kinematic tree by the recursive
algorithms: M by CRBA, fd by ABA, id and the bias by RNEA, G by RNEA at rest.

C(q, dq), which only the model check and the Ṁ − 2C identity need, is the Christoffel
matrix of the CRBA's M (automatic differentiation of M; docs/robots.md): the dynamics
never use it, they take C dq from the RNEA.
"""

from __future__ import annotations

import re

import casadi as ca

from symtdc.models.base import Friction, JointLimits, RobotModel, friction_expr
from symtdc.models.lagrange import christoffel_coriolis
from symtdc.models.urdf.algorithms import Body, aba, base_acceleration, body_act, crba, links, rnea
from symtdc.models.urdf.params import UrdfParams, urdf_layout
from symtdc.models.urdf.spatial import Transform
from symtdc.models.urdf.tree import Frame, KinematicTree


def _bodies(tree: KinematicTree, theta: dict[str, ca.SX], frame: Frame) -> list[Body]:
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


def function_prefix(name: str) -> str:
    """A C identifier from a model name (``urdf:arm.urdf`` -> ``urdf_arm_urdf_``)."""
    return re.sub(r"\W", "_", name) + "_"


def build_tree_model(
    tree: KinematicTree,
    name: str,
    *,
    payload_frame: str | None = None,
    friction: Friction = "sign",
    friction_velocity: float = 1e-3,
    source: str | None = None,
) -> RobotModel:
    """Build the model's Functions on ``tree`` (payload on ``payload_frame``, default the
    last link)."""
    n = tree.n
    lay = urdf_layout(n)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    tau, ddq = ca.SX.sym("tau", n), ca.SX.sym("ddq", n)
    theta = ca.SX.sym("theta", lay.size)
    th = {k: theta[lay.slice(k)] for k in lay.names}
    frame = tree.last_link_frame() if payload_frame is None else tree.frame(payload_frame)
    bodies = _bodies(tree, th, frame)
    L = links(tree, q)
    a0 = base_acceleration(th["g"], tree.gravity_direction)
    f = friction_expr(dq, th["Fc"], th["Fv"], friction, friction_velocity)
    M = crba(tree, L, bodies)
    G = rnea(tree, L, bodies, None, None, a0)
    b = rnea(tree, L, bodies, dq, None, a0)
    tau_id = rnea(tree, L, bodies, dq, ddq, a0) + f
    ddq_fd = aba(tree, L, bodies, dq, tau - f, a0)
    C = christoffel_coriolis(M, q, dq)
    pre = function_prefix(name)
    nominal = UrdfParams(
        n,
        {
            "Fc": tuple(tree.friction),
            "Fv": tuple(tree.damping),
            "payload_m": (0.0,),
            "payload_c": (0.0, 0.0, 0.0),
            "payload_I": (0.0,) * 6,
            "g": (tree.gravity,),
        },
    ).pack()
    js = tree.joints
    fd_args = [q, dq, tau, theta], [ca.cse(ddq_fd)], ["q", "dq", "tau", "theta"], ["ddq"]
    return RobotModel(
        name=name,
        n=n,
        friction=friction,
        friction_velocity=float(friction_velocity),
        M=ca.Function(pre + "M", [q, theta], [ca.cse(M)], ["q", "theta"], ["M"]),
        C=ca.Function(pre + "C", [q, dq, theta], [C], ["q", "dq", "theta"], ["C"]),
        G=ca.Function(pre + "G", [q, theta], [ca.cse(G)], ["q", "theta"], ["G"]),
        f=ca.Function(pre + "f", [dq, theta], [f], ["dq", "theta"], ["f"]),
        fd=ca.Function(pre + "fd", *fd_args),
        fd_call=ca.Function(pre + "fd_call", *fd_args, {"never_inline": True}),
        id=ca.Function(
            pre + "id", [q, dq, ddq, theta], [ca.cse(tau_id)], ["q", "dq", "ddq", "theta"], ["tau"]
        ),
        bias=ca.Function(pre + "bias", [q, dq, theta], [ca.cse(b)], ["q", "dq", "theta"], ["b"]),
        layout=lay,
        nominal=tuple(float(x) for x in nominal),
        joint_names=tree.joint_names,
        limits=JointLimits(
            lower=tuple(j.lower for j in js),
            upper=tuple(j.upper for j in js),
            velocity=tuple(j.velocity for j in js),
            effort=tuple(j.effort for j in js),
        ),
        source=source,
    )
