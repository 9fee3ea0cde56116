"""Every designed gain set runs at its h: the observer error decays as condition 5 says.

Scenario of test_lmi_convergence.py (section 5, eq. (48) as printed, h = 1 ms, F = paper,
x̂1 off by 0.02 rad and x̂2 by 2 rad/s at t = 0). Condition 5's certificate says that the
sampled linear part shrinks V = eᵀ P e by κ per sample, so ‖e‖_P falls by ten within
t_10 = ln 10 / (rate / 2), rate = −ln κ / h (docs/lmi.md §13). The switching terms and the
residual of the sampled loop add a band the certificate does not size; the test checks
that the error is below a tenth of its start from t_10 on, in the certificate's norm and in
the Euclidean one.

F = model (designed with no box options, so over the box of the default reference) has a
residual band of about 0.45 rad/s in e_x2 in that scenario (docs/lmi.md §13), a sixth of
the start above; its decay is shown from a start the band does not mask, the plant on the
reference (q̇(0) = q̇_d(0) = 2π) and x̂2 4 rad/s low. Both runs, and the run `symtdc
simulate` makes (observer exact at t = 0), must stay in the box C̄ was computed for.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.controllers import ObserverOptions, build_controller, default_gains
from symtdc.lmi import Sampling, check_lemma1, load_observer_gains
from symtdc.models import build_model
from symtdc.simulation import SimSettings, simulate

DX1, DX2 = 0.02, 2.0
#: (dq0, offset of x̂1, offset of x̂2) of each design's decay run
START = {"default": (0.0, DX1, DX2), "T10": (0.0, DX1, DX2), "model": (2 * math.pi, 0.0, -4.0)}
DESIGNS = {
    "default": [],  # T searched
    "T10": ["--T", "10,10", "--eta-min", "0.01"],
    # F = model with no box options: the box of the default reference, |q| <= 1.2,
    # |dq| <= 1.6 * 2 pi, Cbar = 67.95, eight substeps (docs/lmi.md §13)
    "model": ["--F", "model"],
}
SUBSTEPS = {"default": 1, "T10": 1, "model": 8}


def observer_error(og, options, time=1.0, start=(0.0, DX1, DX2)):
    """Run with the observer off by ``start`` = (dq0, dx1, dx2) at t = 0 (q(0) = 0), or
    exact as `symtdc simulate` starts it when ``start`` is None."""
    gains = default_gains("velocity-free", 2).replace(**og.values())
    ctrl = build_controller("velocity-free", gains=gains, observer=options)
    lay = ctrl.z_layout
    dq0, dx1, dx2 = (0.0, 0.0, 0.0) if start is None else start
    z0 = None
    if start is not None:  # x2(0) = dq0 - T q(0) = dq0
        vals = {f.name: np.zeros(f.size) for f in lay.fields}
        vals.update(xh1=np.full(2, dx1), xh2=np.full(2, dq0 + dx2), primed=np.ones(1))
        z0 = lay.pack(vals)
    res = simulate(ctrl, build_model("printed"), z0=z0,
                   settings=SimSettings(time=time, dq0=(dq0, dq0)))  # fmt: skip
    T = np.asarray(og.T)
    e1 = res["xh1"] - res["q"]
    e2 = res["xh2"] - (res["dq"] - T * res["q"])  # x2 = dq - T q
    return res.t, np.hstack([e1, e2]), res


@pytest.mark.parametrize("name", list(DESIGNS))
def test_designed_gains_decay_at_the_rate_condition_5_certifies(name, tmp_path, capsys):
    f = tmp_path / "d.json"
    assert main(["lmi", "design", *DESIGNS[name], "--json", str(f)]) == 0
    nxt = capsys.readouterr().out.splitlines()[-1]
    # the printed next step runs the observer as it was certified
    assert nxt.startswith("next: symtdc simulate --controller velocity-free")
    assert nxt.endswith(f"--observer-gains {f}")
    assert ("--observer-f model --observer-substeps 8" in nxt) == (name == "model")
    d = json.loads(f.read_text())
    og = load_observer_gains(f)
    sampling = Sampling(d["sampling"]["h"], d["sampling"]["substeps"])
    assert sampling.h == 1e-3 and sampling.substeps == SUBSTEPS[name]
    cbar = d["design"]["lipschitz"]
    rep = check_lemma1(og, cbar, sampling=sampling)
    assert rep.holds
    c5 = rep.sampled
    assert c5.rho < 1 and c5.certificate is not None
    P = np.diag(np.r_[c5.certificate.p1, c5.certificate.p2])
    t_10 = math.log(10) / (0.5 * c5.verification.decay_rate)
    F = "model" if name == "model" else "paper"
    options = ObserverOptions(F=F, substeps=sampling.substeps)
    _, dx1, dx2 = START[name]
    t, e, res = observer_error(og, options, start=START[name])
    np.testing.assert_allclose(e[0], [dx1, dx1, dx2, dx2], atol=1e-12)  # the injected error
    after = t >= t_10
    assert after.sum() > 100  # the prediction falls inside the run
    nP = np.sqrt(np.einsum("ki,ij,kj->k", e, P, e))
    assert nP[after].max() < 0.1 * nP[0]
    n2 = np.linalg.norm(e, axis=1)
    assert n2[after].max() < 0.1 * n2[0]
    assert np.all(np.isfinite(e))  # no divergence over the run
    if name == "model":
        # the box of sin(2 pi t): 1.2 max |q_d|, 1.6 max |dq_d| (symtdc/lmi/box.py)
        box = d["lipschitz_report"]["box"]
        q_max, dq_max = np.asarray(box["q_max"]), np.asarray(box["dq_max"])
        np.testing.assert_allclose([q_max, dq_max], [[1.2] * 2, [1.6 * 2 * math.pi] * 2])
        # --require-lmi takes C̄ over the box of the run's own reference: the printed next
        # step runs, and fewer substeps than the design's are refused (exit 3)
        sim = ["simulate", "--controller", "velocity-free", "--observer-f", "model",
               "--observer-gains", str(f), "--require-lmi", "--time", "0.5", "--quiet"]  # fmt: skip
        assert main([*sim, "--observer-substeps", "8"]) == 0
        assert main([*sim, "--observer-substeps", "4"]) == 3
        assert "condition 5" in capsys.readouterr().err
        plain = observer_error(og, options, start=None)[2]  # as symtdc simulate runs it
        paper = observer_error(og, options)[2]  # the offsets of the paper's scenario
        for r in (res, plain, paper):
            # q, the plant's dq and F's input dq_hat = x2_hat + T q stay in the box, so the
            # segment between dq and dq_hat does too: Cbar holds along the whole run
            dq_hat = r["xh2"] + np.asarray(og.T) * r["q"]
            assert np.all(np.isfinite(dq_hat))
            assert np.all(np.abs(r["q"]) < q_max)
            assert np.all(np.abs(r["dq"]) < dq_max)
            assert np.all(np.abs(dq_hat) < dq_max)
