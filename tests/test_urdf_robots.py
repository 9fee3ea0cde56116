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
