"""Default scenarios of the robots: the table's M̄ is the rule's, the reference stays in
the joint limits and starts at rest, and Lemma 2 holds on it."""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.models.urdf.robots import ROBOTS, load_robot, robot_scenario
from symtdc.models.urdf.scenario import CHECK_SAMPLES, PERIOD, design_mbar
from symtdc.reference import Reference

pytest.importorskip("pinocchio")


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot(request):
    name = request.param
    model = load_robot(name)
    return name, model, robot_scenario(name, model)


def test_table_mbar_is_the_rule(robot):
    """Recompute the convex design; the table keeps it to 3 significant digits (1 % leaves
    room for the solver's last digits)."""
    name, model, _ = robot
    np.testing.assert_allclose(design_mbar(model), ROBOTS[name].Mbar, rtol=1e-2)


def test_lemma2_holds_on_the_reference(robot):
    _, _, sc = robot
    assert sc.lemma2_holds and 0 < sc.lemma2[0] <= sc.lemma2[1] < 1


def test_reference_inside_limits_and_starts_at_rest(robot):
    _, model, sc = robot
    ref = Reference.parse(sc.reference, model.n)
    qd, dqd, ddqd = (np.asarray(x).ravel() for x in ref.fn(0.0))
    np.testing.assert_allclose(qd, sc.q0, atol=1e-12)
    np.testing.assert_allclose(dqd, 0.0, atol=1e-12)
    np.testing.assert_allclose(ddqd, 0.0, atol=1e-12)
    t = np.linspace(0, sc.time, CHECK_SAMPLES)
    Q = np.asarray(ref.fn.map(t.size)(t)[0])
    lo = np.asarray(model.limits.lower)[:, None]
    hi = np.asarray(model.limits.upper)[:, None]
    assert np.all(Q >= lo) and np.all(Q <= hi)
    # periodic: back at the start after one period
    np.testing.assert_allclose(np.asarray(ref.fn(PERIOD)[0]).ravel(), qd, atol=1e-9)
