"""Designed gains make the observer's estimation error converge in the paper's scenario.

Scenario of section 5: eq. (48) as printed, q_d = sin 2 pi t, h = 1 ms, q(0) = q_d(0),
dq(0) = 0, velocity-free controller with the observer's F = ``paper`` (C̄ = 0). The
observer starts with an estimation error (x̂1 off by 0.02 rad, x̂2 by 2 rad/s), so that
there is something to converge from: on its own the observer starts exact.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.controllers import ObserverOptions, build_controller, default_gains
from symtdc.lmi import check_lemma1, load_observer_gains
from symtdc.models import build_model
from symtdc.simulation import SimSettings, simulate

DX1, DX2 = 0.02, 2.0


def run(gains, time=3.0):
    ctrl = build_controller("velocity-free", gains=gains, observer=ObserverOptions(F="paper"))
    lay = ctrl.z_layout
    T = np.asarray(gains.observer.T)
    vals = {f.name: np.zeros(f.size) for f in lay.fields}
    q0 = np.zeros(2)  # q_d(0) = sin 0
    vals.update(xh1=q0 + DX1, xh2=-T * q0 + DX2, primed=np.ones(1))
    res = simulate(ctrl, build_model("printed"), settings=SimSettings(time=time),
                   z0=lay.pack(vals))  # fmt: skip
    e_q = res["xh1"] - res["q"]
    e_dq = res["xh2"] + T * res["xh1"] - res["dq"]  # velocity estimate x̂2 + T x̂1
    return res.t, e_q, e_dq


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    f = tmp_path_factory.mktemp("lmi") / "design.json"
    assert main(["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--json", str(f)]) == 0
    return load_observer_gains(f)


def test_designed_gains_pass_lemma1_and_the_observer_converges(designed):
    assert check_lemma1(designed, 0.0).holds
    g = default_gains("velocity-free", 2).replace(**designed.values())
    t, e_q, e_dq = run(g)
    np.testing.assert_allclose(np.abs(e_dq[0]), DX2 + 10 * DX1)  # the injected error
    late = t >= 1.5
    assert np.abs(e_q[late]).max() < 1e-3  # x̂1 slides on q within ~k1 h
    assert np.abs(e_dq[late]).max() < 0.1  # > 20x smaller than at t = 0
    # monotone in the large: each window's worst error is below the previous one's
    # (after 1 s the error chatters in its band, ~0.05 rad/s: docs/lmi.md §13)
    windows = [(0.0, 0.1), (0.1, 0.3), (0.3, 1.0)]
    worst = [np.abs(e_dq[(t >= a) & (t < b)]).max() for a, b in windows]
    assert all(b < a for a, b in itertools.pairwise(worst)), worst


def test_papers_gains_do_not_converge_from_the_same_error():
    g = default_gains("velocity-free", 2)
    assert not check_lemma1(g, 0.0).holds  # condition 3 fails (test_lmi_check)
    t, e_q, e_dq = run(g)
    late = t >= 1.5
    assert np.abs(e_dq[late]).min() > 1.0  # still more than half the initial error
    assert np.abs(e_q[late]).max() > 0.5  # and x̂1 drifts away from q
