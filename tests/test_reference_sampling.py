"""Reference.sample (numpy over the instruction list) against CasADi's own evaluation.

Same operations in the same order, so only the elementary functions' last bit may differ
(numpy's and the C library's sin, exp, ...): a few ulp of the largest value.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from symtdc.reference import Reference


def _casadi(ref: Reference, t: np.ndarray) -> np.ndarray:
    return np.vstack([np.asarray(a) for a in ref.fn.map(t.size)(t.reshape(1, -1))])


@pytest.mark.parametrize(
    "text",
    [
        "sin(2*pi*t)",
        "0.5*cos(3*t); tanh(t - 1)*exp(-t)",
        "sqrt(t + 1)*atan(t); log(t + 2)**1.5",
        "fmin(t, 2) + fmax(t, 3); tan(0.1*t)",
        "t**3 - 2*t; 1/(1 + t*t)",
    ],
)
def test_numpy_sampling_equals_casadi(text):
    ref = Reference.parse(text, 2)
    t = np.linspace(0.0, 5.0, 2001)
    want = _casadi(ref, t)
    got = ref.sample(t)
    assert got.shape == (6, t.size)
    assert_allclose(got, want, rtol=0, atol=8 * np.finfo(float).eps * np.abs(want).max())


def test_sampling_falls_back_to_casadi_for_other_functions():
    # an MX Function is not walked instruction by instruction: CasADi evaluates it
    t = ca.MX.sym("t")
    fn = ca.Function("r", [t], [ca.sin(t), ca.cos(t), -ca.sin(t)], ["t"], ["qd", "dqd", "ddqd"])
    ref = Reference(fn, "mx")
    ts = np.linspace(0, 1, 7)
    assert ref._program is None  # no instruction list for numpy
    assert_allclose(ref.sample(ts), np.vstack([np.sin(ts), np.cos(ts), -np.sin(ts)]), atol=1e-15)
