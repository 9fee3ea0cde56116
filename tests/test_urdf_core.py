"""URDF models on the project's own files: agreement with Pinocchio, payload, friction,
locked joints, the paper's 2-link arm against the Lagrange model, and input errors.

Pinocchio (the ``robots`` extra) parses; the dynamics under test are ours. Tolerances:
the algorithms do O(10^3) double operations on O(1) numbers, so round-off stays near
1e-14 of the largest entry; 1e-10 (the issue's target) leaves room for that and fails
on any modelling mistake (those show up at 1e-3 or larger).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from symtdc.errors import ParameterError, SymtdcInputError, UnknownNameError
from symtdc.models import build_model
from symtdc.models.urdf import MissingExtraError, UrdfParams, load_urdf
from symtdc.params import ArmParams

from urdf_support import ARM4, PAPER_2LINK, frictionless, our_terms, pin_terms, rel_err

pin = pytest.importorskip("pinocchio")

RTOL = 1e-10


@pytest.fixture(scope="module")
def arm4():
    return load_urdf(ARM4)


@pytest.fixture(scope="module")
def arm4_pin():
    from symtdc.models.urdf import load_pinocchio

    return load_pinocchio(ARM4)


def test_arm4_parsed_joint_kinds(arm4_pin, arm4):
    kinds = [arm4_pin.joints[i].shortname() for i in range(1, arm4_pin.njoints)]
    # revolute about z, unaligned revolute, prismatic, continuous (nq = 2 in Pinocchio)
    assert kinds == [
        "JointModelRZ",
        "JointModelRevoluteUnaligned",
        "JointModelPX",
        "JointModelRUBY",
    ]
    assert arm4.n == 4
    assert arm4.joint_names == ("joint1", "joint2", "joint3", "joint4")
    assert arm4.limits.lower[:3] == (-2.5, -2.0, -0.1)
    assert np.isinf(arm4.limits.upper[3])  # continuous


def test_arm4_agrees_with_pinocchio(arm4, arm4_pin):
    rng = np.random.default_rng(1)
    th = frictionless(arm4)
    worst: dict[str, float] = {}
    for _ in range(60):
        q, dq, ddq = (rng.uniform(-3, 3, 4) for _ in range(3))
        tau = rng.uniform(-20, 20, 4)
        ref = pin_terms(pin, arm4_pin, q, dq, ddq, tau)
        ours = our_terms(arm4, q, dq, ddq, tau, th)
        for k in ref:
            worst[k] = max(worst.get(k, 0.0), rel_err(ours[k], ref[k]))
    assert max(worst.values()) < RTOL, worst


def test_theta_default_holds_the_files_friction_and_gravity(arm4):
    p = UrdfParams.from_theta(4, arm4.theta_default)
    assert p.values["Fc"] == (0.2, 0.1, 0.5, 0.05)
    assert p.values["Fv"] == (0.1, 0.05, 1.0, 0.02)
    assert p.values["payload_m"] == (0.0,)
    assert p.values["g"] == pytest.approx((9.81,))


def test_friction_enters_as_a_torque(arm4):
    """fd with friction = ABA of tau - f, id = RNEA + f; f = Fc sign(dq) + Fv dq."""
    rng = np.random.default_rng(2)
    th = arm4.theta_default
    th0 = frictionless(arm4)
    Fc, Fv = np.array([0.2, 0.1, 0.5, 0.05]), np.array([0.1, 0.05, 1.0, 0.02])
    for _ in range(10):
        q, dq, ddq = (rng.uniform(-2, 2, 4) for _ in range(3))
        tau = rng.uniform(-10, 10, 4)
        f = Fc * np.sign(dq) + Fv * dq
        fd = np.asarray(arm4.fd(q, dq, tau, th)).ravel()
        np.testing.assert_allclose(fd, np.asarray(arm4.fd(q, dq, tau - f, th0)).ravel(), atol=1e-12)
        tid = np.asarray(arm4.id(q, dq, ddq, th)).ravel()
        np.testing.assert_allclose(
            tid, np.asarray(arm4.id(q, dq, ddq, th0)).ravel() + f, atol=1e-12
        )


def test_payload_agrees_with_pinocchio_inertia_on_the_frame(arm4_pin):
    """A payload (mass, CoM, inertia) on a named frame = Pinocchio's body inertia plus the
    payload moved to the joint frame by the frame's placement."""
    model = load_urdf(ARM4, payload_frame="flange_link")
    mass, com = 1.3, np.array([0.02, -0.01, 0.05])
    I6 = np.array([0.003, 0.004, 0.002, 0.0005, -0.0002, 0.0001])
    th = (
        UrdfParams.from_theta(4, frictionless(model))
        .replace(payload_m=mass, payload_c=com, payload_I=I6)
        .pack()
    )
    pm = arm4_pin.copy()
    fid = pm.getFrameId("flange_link")
    fr = pm.frames[fid]
    Ic = np.array([[I6[0], I6[3], I6[4]], [I6[3], I6[1], I6[5]], [I6[4], I6[5], I6[2]]])
    pm.inertias[fr.parentJoint] += fr.placement.act(pin.Inertia(mass, com, Ic))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, dq, ddq = (rng.uniform(-3, 3, 4) for _ in range(3))
        tau = rng.uniform(-20, 20, 4)
        ref = pin_terms(pin, pm, q, dq, ddq, tau)
        ours = our_terms(model, q, dq, ddq, tau, th)
        for k in ref:
            assert rel_err(ours[k], ref[k]) < RTOL, k


def test_default_payload_frame_is_the_last_link():
    a = load_urdf(ARM4)
    b = load_urdf(ARM4, payload_frame="link4")
    th = (
        UrdfParams.from_theta(4, a.theta_default)
        .replace(payload_m=2.0, payload_c=(0.0, 0.1, 0.0), payload_I=(0.0,) * 6)
        .pack()
    )
    q = np.array([0.3, -0.4, 0.05, 1.0])
    np.testing.assert_array_equal(np.asarray(a.M(q, th)), np.asarray(b.M(q, th)))


def test_locked_joint_equals_full_model_at_rest_in_that_joint(arm4_pin):
    """Locking joint3 at s: the reduced model's torques are the full model's rows of the
    other joints with joint3 at s, its velocity and acceleration zero."""
    s = 0.07
    model = load_urdf(ARM4, ["joint3"], [s])
    assert model.n == 3 and model.joint_names == ("joint1", "joint2", "joint4")
    th = frictionless(model)
    rng = np.random.default_rng(4)
    keep = [0, 1, 3]
    for _ in range(20):
        q, dq, ddq = (rng.uniform(-3, 3, 3) for _ in range(3))
        full = lambda x, fill: np.insert(x, 2, fill)  # noqa: E731
        tau_full = pin_terms(pin, arm4_pin, full(q, s), full(dq, 0.0), full(ddq, 0.0), np.zeros(4))
        tau = np.asarray(model.id(q, dq, ddq, th)).ravel()
        assert rel_err(tau, tau_full["id"][keep]) < RTOL
        M = np.asarray(model.M(q, th))
        assert rel_err(M, tau_full["M"][np.ix_(keep, keep)]) < RTOL


def test_paper_2link_urdf_reproduces_lagrange():
    """The paper's arm written as a URDF equals the Euler–Lagrange model to 1e-12:
    M, C (both Christoffel), G, f, fd and id, with the paper's parameters."""
    urdf = load_urdf(PAPER_2LINK)
    lag = build_model("lagrange", 2)
    th_l = ArmParams.paper().pack()
    th_u = UrdfParams.from_theta(2, urdf.theta_default).replace(g=9.8).pack()
    rng = np.random.default_rng(5)
    for _ in range(100):
        q, dq, ddq = (rng.uniform(-np.pi, np.pi, 2) for _ in range(3))
        tau = rng.uniform(-10, 10, 2)
        pairs = [
            (urdf.M(q, th_u), lag.M(q, th_l)),
            (urdf.C(q, dq, th_u), lag.C(q, dq, th_l)),
            (urdf.G(q, th_u), lag.G(q, th_l)),
            (urdf.f(dq, th_u), lag.f(dq, th_l)),
            (urdf.fd(q, dq, tau, th_u), lag.fd(q, dq, tau, th_l)),
            (urdf.id(q, dq, ddq, th_u), lag.id(q, dq, ddq, th_l)),
        ]
        for a, b in pairs:
            assert rel_err(a, b) < 1e-12


def test_model_checks_pass_on_urdf(arm4):
    from symtdc.models.checks import Box, check_properties

    params = UrdfParams.from_theta(4, arm4.theta_default).replace(
        payload_m=0.5, payload_c=(0.0, 0.0, 0.05), payload_I=(0.0,) * 6
    )
    res = check_properties(arm4, params, Box(samples=64))
    assert all(c.passed for c in res), [(c.name, c.worst) for c in res]


def test_urdf_params_validation():
    p = UrdfParams.from_theta(2, np.r_[np.zeros(4), 0.0, np.zeros(3), np.zeros(6), 9.81])
    with pytest.raises(ParameterError, match="payload_m"):
        p.replace(payload_m=-1.0)
    with pytest.raises(ParameterError, match="payload_I"):
        p.replace(payload_I=(1.0, 0.1, 0.1, 0, 0, 0))  # violates the triangle inequality
    with pytest.raises(UnknownNameError, match="unknown URDF parameter"):
        p.replace(m=(1.0,))
    with pytest.raises(SymtdcInputError, match="Fc: expected 2"):
        p.replace(Fc=(1.0,))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"path": "no/such.urdf"}, "no such file"),
        ({"path": ARM4, "locked_joints": ["nope"]}, "no joint"),
        ({"path": ARM4, "locked_joints": ["joint3"], "q_locked": [0.1, 0.2]}, "q_locked"),
        ({"path": ARM4, "payload_frame": "nope"}, "payload frame"),
    ],
)
def test_bad_input_is_one_line(kwargs, match):
    with pytest.raises(SymtdcInputError, match=match) as info:
        load_urdf(**kwargs)
    assert "\n" not in str(info.value)


def test_not_a_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'/></robot>")
    with pytest.raises(ParameterError, match=r"joint .j.: no <parent"):
        load_urdf(bad)


def test_floating_joint_is_refused(tmp_path):
    text = ARM4.read_text().replace(
        'name="joint1" type="revolute"', 'name="joint1" type="floating"'
    )
    path = tmp_path / "floating.urdf"
    path.write_text(text)
    with pytest.raises(ParameterError, match=r"degrees of freedom|not supported"):
        load_urdf(path)


def test_without_pinocchio_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pinocchio", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'symtdc\[robots\]'"):
        load_urdf(ARM4)


def test_load_urdf_is_exported_by_the_models_package():
    """``from symtdc.models import load_urdf`` is the loader itself (issue 22, point 7)."""
    import symtdc.models
    from symtdc.models import load_urdf as exported

    assert exported is load_urdf
    assert "load_urdf" in symtdc.models.__all__
    with pytest.raises(AttributeError, match="no attribute 'build_urdf'"):
        symtdc.models.build_urdf  # noqa: B018
