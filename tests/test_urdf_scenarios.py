"""Default scenarios of the robots: the table's M̄ and observer gains are the rule's, the
reference stays in the joint limits and starts at rest, Lemma 2, the sampled TDE loop
condition and Lemma 1 hold on it."""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.models import model_scenario
from symtdc.models.urdf.robots import ROBOTS, load_robot
from symtdc.models.urdf.scenario import (
    CHECK_SAMPLES,
    DESIGN_SAMPLES,
    LAM_MARGIN,
    OBSERVER_BY_N,
    PERIOD,
    design_ks,
    design_mbar,
    inertia_samples,
    loop_limit,
    lower_limit_at,
    reference_samples,
)
from symtdc.reference import Reference
from symtdc.sampled_tde import eig_range

pytest.importorskip("pinocchio")


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot(request):
    name = request.param
    model = load_robot(name)
    return name, model, model_scenario(f"robot:{name}", model)


@pytest.mark.slow
def test_table_mbar_is_the_rule(robot):
    """Recompute the convex design (slow: the box's cutting planes take 40 s on the
    Panda). Its optimum (the worst Lemma 2 norm) is unique, its M̄ need not be (entries
    off the binding constraints are free): so the table's M̄ must reach the recomputed
    worst norm to 1e-3 (3-digit rounding, the solver's last digits) on the design
    samples and the box, and keep λ_max within the design's bound (0.5 % for the
    rounding)."""
    from symtdc.lemma2 import box_samples, inertia_at, worst_norm
    from symtdc.models.urdf.scenario import BOX_SAMPLES, band

    name, model, _ = robot
    lam = LAM_MARGIN * loop_limit(model.n, ROBOTS[name].observer)
    th = model.theta_default
    Ms = inertia_samples(model, reference_samples(model, DESIGN_SAMPLES), th)
    lo, width = band(model)
    Mb = inertia_at(model, th, box_samples(lo + width, BOX_SAMPLES, 0, lo))
    Minv = np.linalg.inv(np.concatenate([Ms, Mb]))
    best = design_mbar(model, lam)
    table = np.array(ROBOTS[name].Mbar)
    assert worst_norm(Minv, table) == pytest.approx(worst_norm(Minv, best), abs=1e-3)
    assert worst_norm(Minv, table) < 1
    assert eig_range(Ms, table)[1] <= lam * 1.005 and eig_range(Ms, best)[1] <= lam * 1.005


def test_table_mbar_meets_the_sampled_loop(robot):
    """On the 401 check samples every eigenvalue of M⁻¹M̄ lies inside the stable interval
    (λ_lo, λ_lim) of the velocity-free loop on encoders, with the table's own observer
    gains and K_S, and λ_lo has the design's factor 2 of room below the smallest."""
    name, model, _ = robot
    r = ROBOTS[name]
    lim = loop_limit(model.n, r.observer)
    low = lower_limit_at(model.n, r.observer, r.KS)
    Ms = inertia_samples(model, reference_samples(model, CHECK_SAMPLES), model.theta_default)
    lo, hi = eig_range(Ms, np.array(r.Mbar))
    assert low <= 0.5 * lo * 1.01 and hi < lim < 1


def test_table_ks_is_the_rule(robot):
    """Recompute K_S (bisection on the loop's lower limit; 2 digits, rounded down)."""
    name, model, _ = robot
    r = ROBOTS[name]
    assert design_ks(model, r.Mbar, r.observer) == r.KS


def test_table_observer_passes_lemma1(robot):
    """The stored (rounded) observer gains pass all five conditions at h = 1 ms."""
    from symtdc.controllers import ObserverGains
    from symtdc.lmi import check_lemma1
    from symtdc.lmi.sampling import Sampling

    name, model, _ = robot
    og = ObserverGains.default(model.n).replace(**ROBOTS[name].observer)
    rep = check_lemma1(og, 0.0, sampling=Sampling(1e-3, 1))
    assert rep.holds, rep.failing


@pytest.mark.slow
@pytest.mark.parametrize("n", sorted(OBSERVER_BY_N))
def test_table_observer_is_the_design(n):
    """``lmi design`` for n joints (C̄ = 0, h = 1 ms, one substep) gives the table's gains
    to its 4 significant digits (rtol 1e-3: the solver's last digits)."""
    from symtdc.lmi.robots import design_observer

    got = design_observer(n)
    for k, x in OBSERVER_BY_N[n].items():
        np.testing.assert_allclose(got[k], x, rtol=1e-3, err_msg=f"n = {n}, {k}")


@pytest.mark.parametrize("n", sorted(OBSERVER_BY_N))
def test_observer_table_passes_lemma1(n):
    """Every stored design passes all five conditions at h = 1 ms (fast: a check, no
    design)."""
    from symtdc.controllers import ObserverGains
    from symtdc.lmi import check_lemma1
    from symtdc.lmi.sampling import Sampling

    og = ObserverGains.default(n).replace(**OBSERVER_BY_N[n])
    assert check_lemma1(og, 0.0, sampling=Sampling(1e-3, 1)).holds


def test_lemma2_holds_on_the_reference(robot):
    _, _, sc = robot
    assert 0 < sc.lemma2[0] <= sc.lemma2[1] < 1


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
