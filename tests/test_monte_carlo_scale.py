"""Monte Carlo ``scale`` multiplies each joint's own nominal value (issue 21, "The tests":
with equal masses on both joints a reader that used joint 1's nominal for every joint
passed)."""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.experiment import Experiment
from symtdc.sweep.apply import nominal_values
from symtdc.sweep.spec import monte_carlo_cases

NAMES = ("Mbar", "KD", "KP")


def _nominal(m=(0.5, 2.0), Mbar=(0.05, 0.2)):
    res = Experiment(sets={"m": m, "Mbar": Mbar}).resolve()
    return nominal_values(res.params, res.gains)


def test_the_nominal_values_are_the_experiments():
    nom = _nominal()
    assert tuple(nom["m"]) == (0.5, 2.0) and tuple(nom["Mbar"]) == (0.05, 0.2)


@pytest.mark.parametrize("name", ["m", "Mbar"])
def test_a_vector_scale_uses_each_joints_nominal(name):
    nom = np.asarray(_nominal()[name])
    spec = {"runs": 200, "seed": 3, "parameters": {name: {"scale": "uniform", "low": 0.9,
                                                          "high": 1.1}}}  # fmt: skip
    got = np.array([c.changes[name] for c in monte_carlo_cases(spec, _nominal(), NAMES, 2)])
    assert got.shape == (200, 2)
    factors = got / nom  # each joint's factor, from its own nominal
    assert factors.min() >= 0.9 - 1e-12 and factors.max() <= 1.1 + 1e-12
    # both joints spread over the whole interval (joint 2 is not joint 1's value scaled)
    assert np.all(factors.min(axis=0) < 0.92) and np.all(factors.max(axis=0) > 1.08)


def test_a_per_joint_scale_uses_that_joints_nominal():
    spec = {"runs": 50, "seed": 1, "parameters": {"m_2": {"scale": "normal", "mean": 1.0,
                                                          "std": 0.01}}}  # fmt: skip
    got = np.array([c.changes["m_2"] for c in monte_carlo_cases(spec, _nominal(), NAMES, 2)])
    assert np.all(np.abs(got / 2.0 - 1.0) < 0.06)  # 6 sigma around m_2 = 2 kg, not 0.5 kg
    assert abs(got.mean() - 2.0) < 0.01


def test_scaled_cases_run_with_the_scaled_masses():
    from symtdc.sweep.apply import apply_case

    res = Experiment(sets={"m": (0.5, 2.0)}).resolve()
    spec = {"runs": 3, "seed": 0, "parameters": {"m": {"scale": "uniform", "low": 0.5,
                                                       "high": 0.6}}}  # fmt: skip
    for case in monte_carlo_cases(spec, nominal_values(res.params, res.gains), NAMES, 2):
        applied = apply_case(case, res.params, res.gains, 2)
        m = np.asarray(applied.params.m)
        assert 0.25 <= m[0] <= 0.3 and 1.0 <= m[1] <= 1.2, m
