"""A plant split into calls of one RK4 step (many links: smaller C for gcc) computes what
the fused plant computes, interpreted and compiled."""

from __future__ import annotations

import numpy as np
import pytest

import symtdc.simulation.plant as plant
from symtdc.experiment import Experiment
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.simulation.loop import build_closed_loop
from symtdc.simulation.plant import IntegratorOptions, plant_step


def test_split_plant_equals_the_fused_one():
    model = build_model("lagrange", 3)
    opts = IntegratorOptions(substeps=4)
    rng = np.random.default_rng(0)
    th = ArmParams.default(3).pack()
    split = plant_step(model, 1e-3, opts, split=True)
    fused = plant_step(model, 1e-3, opts, split=False)
    assert split.is_a("MXFunction") and fused.is_a("SXFunction")
    for _ in range(5):
        x, tau = rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 3)
        for a, b in zip(split(x, tau, th), fused(x, tau, th), strict=True):
            # the same RK4 stages in the same order: equal to rounding
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14, atol=1e-14)


@pytest.mark.toolchain
def test_compiled_split_loop_equals_the_interpreted_fused_one(gcc, tmp_path, monkeypatch):
    exp = Experiment.from_fields(controller="velocity-free", time=0.3)
    fused = exp.run()
    monkeypatch.setattr(plant, "SPLIT_OPERATIONS", 10)  # split even the 2-link arm
    ctrl, model, res = exp.build()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    assert loop.step.is_a("MXFunction")  # the calls stay calls
    split_vm = exp.run()
    split_c = Experiment.from_fields(controller="velocity-free", time=0.3, compiled=True).run(
        cache=str(tmp_path)
    )
    for r in (split_vm, split_c):
        np.testing.assert_allclose(r["q"], fused["q"], rtol=1e-12, atol=1e-12)
        for k, v in fused.metrics.items():
            np.testing.assert_allclose(r.metrics[k], v, rtol=1e-10, atol=1e-14)
