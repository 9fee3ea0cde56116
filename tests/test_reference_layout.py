"""References as CasADi expressions of t, and named layouts."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from symtdc.errors import DimensionError, ParameterError, UnknownNameError
from symtdc.layout import Field, Layout
from symtdc.reference import Reference


def test_sine_reference_and_its_derivatives():
    r = Reference.sine(2)
    t = 0.37
    qd, dqd, ddqd = (np.array(v).ravel() for v in r.fn(t))
    w = 2 * np.pi
    assert_allclose(qd, [np.sin(w * t)] * 2, rtol=1e-14)
    assert_allclose(dqd, [w * np.cos(w * t)] * 2, rtol=1e-14)
    assert_allclose(ddqd, [-(w**2) * np.sin(w * t)] * 2, rtol=1e-14)


def test_parsed_reference_per_joint():
    r = Reference.parse("0.5*cos(t); t**3", 2)
    qd, dqd, ddqd = (np.array(v).ravel() for v in r.fn(2.0))
    assert_allclose(qd, [0.5 * np.cos(2.0), 8.0])
    assert_allclose(dqd, [-0.5 * np.sin(2.0), 12.0])
    assert_allclose(ddqd, [-0.5 * np.cos(2.0), 12.0])


def test_reference_from_expression_rejects_free_symbols():
    t, a = ca.SX.sym("t"), ca.SX.sym("a")
    with pytest.raises(ParameterError, match="other than t"):
        Reference.from_expression(t, a * t)
    with pytest.raises(ParameterError, match="cannot parse"):
        Reference.parse("sin(2*pi*", 2)
    with pytest.raises(DimensionError):
        Reference.from_callable(3, lambda t: [t, t])


def test_layout_pack_unpack_roundtrip():
    lay = Layout((Field("a", 2), Field("b", 2, 3), Field("c", 1)))
    assert lay.size == 9
    assert lay.entry_names()[:4] == ["a_1", "a_2", "b_1_1", "b_2_1"]
    vals = {"a": [1, 2], "b": np.arange(6).reshape(2, 3), "c": [9]}
    vec = lay.pack(vals)
    back = lay.unpack(vec)
    assert_allclose(back["b"], vals["b"])
    assert_allclose(vec[lay.slice("c")], [9])
    traj = lay.unpack(np.tile(vec[:, None], (1, 4)))
    assert traj["b"].shape == (4, 6)


def test_layout_errors():
    lay = Layout((Field("a", 2),))
    with pytest.raises(UnknownNameError, match="missing"):
        lay.pack({})
    with pytest.raises(DimensionError, match="expected 2"):
        lay.pack({"a": [1, 2, 3]})
    with pytest.raises(UnknownNameError):
        lay.slice("zz")
    with pytest.raises(ValueError, match="duplicate"):
        Layout((Field("a", 1), Field("a", 2)))
