"""The sampled TDE loop (symtdc/sampled_tde.py) against a loop written out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.controllers.table import gains_class
from symtdc.sampled_tde import loop_radius, lower_limit, one_joint_loops, stable_limit

H = 1e-3


def _by_hand(lam: float, KP: float, KD: float) -> float:
    """tdc on measured ``ideal`` signals, one joint, plant a = λ τ / m̄ (m̄ = 1):
    τ_k = τ_{k−1} − a_{k−1} + (−K_D v_k − K_P q_k), a_{k−1} = λ τ_{k−1}; exact ZOH."""
    b = lam
    # τ_k as a row over the state (q, v, τ_{k−1})
    tau = np.array([-KP, -KD, 1.0 - b])
    A = np.array(
        [
            [1.0, H, 0.0] + 0.5 * H * H * b * tau,
            [0.0, 1.0, 0.0] + H * b * tau,
            tau,
        ]
    )
    return float(max(abs(np.linalg.eigvals(A))))


@pytest.mark.parametrize("lam", [0.002, 0.05, 0.5, 1.0, 1.9, 1.95])
def test_tdc_measured_ideal_matches_the_hand_loop(lam):
    g = gains_class("tdc", "measured").default(1).replace(Mbar=(1.0,), KP=(100.0,), KD=(20.0,))
    (loop,) = one_joint_loops("tdc", g, velocity="measured", measurement="ideal", h=H)
    assert loop_radius(loop, lam) == pytest.approx(_by_hand(lam, 100.0, 20.0), abs=1e-12)


def test_limits_bracket_the_crossings():
    """The limits found are where the radius crosses 1 (just inside: below 1; just
    outside: above), and the observer on encoders has the narrowest interval."""
    g = gains_class("velocity-free", "observer").default(1)
    (loop,) = one_joint_loops("velocity-free", g, velocity="observer", measurement="difference")
    hi, lo = stable_limit([loop], 0.1), lower_limit([loop], 0.1)
    assert hi is not None and 0 < lo < 0.1 < hi < 1
    assert loop_radius(loop, hi * 0.999) < 1 < loop_radius(loop, hi * 1.001)
    assert loop_radius(loop, lo * 1.001) < 1 < loop_radius(loop, lo * 0.999)
    gm = gains_class("age", "measured").default(1)
    (measured,) = one_joint_loops("age", gm, velocity="measured", measurement="ideal")
    hi_m = stable_limit([measured], 0.1)
    assert hi_m is not None and hi_m > 1.9 > hi
