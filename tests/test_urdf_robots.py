"""The robots of example-robot-data (the ``robots`` extra): our recursive dynamics
against Pinocchio's rnea, crba, aba, computeGeneralizedGravity and nonLinearEffects.

1e-10 relative to the largest entry is the issue's target; round-off of these O(10^3)
operations is near 1e-14 (benchmarks/bench_robots.py prints the worst over 1,000 states).
"""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.models.urdf import load_pinocchio
from symtdc.models.urdf.robots import ROBOTS, load_robot, robot_urdf

from urdf_support import frictionless, our_terms, pin_terms, rel_err

pin = pytest.importorskip("pinocchio")


@pytest.mark.parametrize("name", list(ROBOTS))
def test_robot_agrees_with_pinocchio(name):
    r = ROBOTS[name]
    model = load_robot(name)
    pm = load_pinocchio(robot_urdf(name), r.locked, r.q_locked or None)
    assert model.n == pm.nv
    th = frictionless(model)
    rng = np.random.default_rng(7)
    lo = np.where(np.isfinite(model.limits.lower), model.limits.lower, -np.pi)
    hi = np.where(np.isfinite(model.limits.upper), model.limits.upper, np.pi)
    worst: dict[str, float] = {}
    for _ in range(100):
        q = rng.uniform(lo, hi)
        dq, ddq = rng.uniform(-2, 2, model.n), rng.uniform(-5, 5, model.n)
        tau = rng.uniform(-20, 20, model.n)
        ref = pin_terms(pin, pm, q, dq, ddq, tau)
        ours = our_terms(model, q, dq, ddq, tau, th)
        for k in ref:
            worst[k] = max(worst.get(k, 0.0), rel_err(ours[k], ref[k]))
    assert max(worst.values()) < 1e-10, worst


def test_panda_fingers_locked_equal_the_full_model():
    """The Panda with fingers locked at 2 cm: the arm rows of the full 9-joint model with
    the fingers there and at rest (an independent check of the locking)."""
    model = load_robot("panda")
    full = pin.buildModelFromUrdf(str(robot_urdf("panda")))
    th = frictionless(model)
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, dq, ddq = rng.uniform(-1.5, 1.5, 7), rng.uniform(-2, 2, 7), rng.uniform(-5, 5, 7)
        ref = pin_terms(
            pin, full, np.r_[q, 0.02, 0.02], np.r_[dq, 0, 0], np.r_[ddq, 0, 0], np.zeros(9)
        )
        assert rel_err(our_terms(model, q, dq, ddq, np.zeros(7), th)["id"], ref["id"][:7]) < 1e-10
        assert rel_err(np.asarray(model.M(q, th)), ref["M"][:7, :7]) < 1e-10


def test_double_pendulum_against_the_planar_lagrange_arm():
    """example-robot-data's double pendulum is planar (axes x, gravity -z): the planar
    Euler–Lagrange arm with its masses, link length, centre-of-mass distances and inertias
    about x gives the same M, G and id at phi1 = pi/2 - q1, phi2 = -q2 (the URDF's angles
    turn the other way and start from the vertical). What differs is link 1's centre of
    mass 2.2 um off the link line (the planar model has none): a torque of at most
    m1 g |y1| = 5.7e-6 N m in G and id; M takes link 1's offset exactly (through lc)."""
    from symtdc.models import build_model
    from symtdc.models.urdf import load_pinocchio
    from symtdc.models.urdf.tree import from_pinocchio
    from symtdc.params import ArmParams

    model = load_robot("double_pendulum")
    tree = from_pinocchio(load_pinocchio(robot_urdf("double_pendulum")), "dp")
    j2 = tree.joints[1]
    assert np.allclose(j2.p[1], 0.0)
    m, lc, inertia = [], [], []
    for j in tree.joints:
        c = j.inertia.h / j.inertia.m
        r2 = c[1] ** 2 + c[2] ** 2
        m.append(j.inertia.m)
        lc.append(float(np.sqrt(r2)))
        inertia.append(float(j.inertia.Io[0, 0] - j.inertia.m * r2))
    params = ArmParams(m=tuple(m), l=(float(j2.p[2]), 0.2), lc=tuple(lc), I=tuple(inertia), g=9.81)
    lag = build_model("lagrange", 2)
    th_l, th_u = params.pack(), frictionless(model)
    rng = np.random.default_rng(9)
    for _ in range(30):
        q, dq, ddq = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        phi = np.array([np.pi / 2 - q[0], -q[1]])
        offset = m[0] * 9.81 * abs(tree.joints[0].inertia.h[1] / m[0])  # 5.7e-6 N m
        # link 2's centre of mass is 0.2 nm off its line: 2e-9 relative in M12
        assert rel_err(model.M(q, th_u), lag.M(phi, th_l)) < 1e-8
        G_l = -np.asarray(lag.G(phi, th_l)).ravel()
        assert np.abs(np.asarray(model.G(q, th_u)).ravel() - G_l).max() <= 1.01 * offset
        tau_l = -np.asarray(lag.id(phi, -dq, -ddq, th_l)).ravel()
        tau_u = np.asarray(model.id(q, dq, ddq, th_u)).ravel()
        assert np.abs(tau_u - tau_l).max() <= 1.01 * offset + 1e-12 * np.abs(tau_l).max()
