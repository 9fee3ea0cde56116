"""Every designed gain set runs at its h: the observer error decays as condition 5 says.

Scenario of test_lmi_convergence.py (section 5, eq. (48) as printed, h = 1 ms, F = paper,
x̂1 off by 0.02 rad and x̂2 by 2 rad/s at t = 0). Condition 5's certificate says that the
sampled linear part shrinks V = eᵀ P e by κ per sample, so ‖e‖_P falls by ten within
t_10 = ln 10 / (rate / 2), rate = −ln κ / h (docs/lmi.md §13). The switching terms and the
residual of the sampled loop add a band the certificate does not size; the test checks
that the error is below a tenth of its start from t_10 on, in the certificate's norm and in
the Euclidean one.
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
DESIGNS = {
    "default": [],  # T searched
    "T10": ["--T", "10,10", "--eta-min", "0.01"],
    # F = model over the paper's motion box: Cbar = 35.97, two substeps (docs/lmi.md §13)
    "model": ["--F", "model", "--q-max", "1.2", "--dq-max", "7"],
}


def observer_error(og, options, time=1.0):
    gains = default_gains("velocity-free", 2).replace(**og.values())
    ctrl = build_controller("velocity-free", gains=gains, observer=options)
    lay = ctrl.z_layout
    vals = {f.name: np.zeros(f.size) for f in lay.fields}
    vals.update(xh1=np.full(2, DX1), xh2=np.full(2, DX2), primed=np.ones(1))  # q(0) = 0
    res = simulate(ctrl, build_model("printed"), settings=SimSettings(time=time),
                   z0=lay.pack(vals))  # fmt: skip
    T = np.asarray(og.T)
    e1 = res["xh1"] - res["q"]
    e2 = res["xh2"] - (res["dq"] - T * res["q"])  # x2 = dq - T q
    return res.t, np.hstack([e1, e2])


@pytest.mark.parametrize(
    "name", [pytest.param(k, marks=pytest.mark.slow) if k == "model" else k for k in DESIGNS]
)
def test_designed_gains_decay_at_the_rate_condition_5_certifies(name, tmp_path):
    f = tmp_path / "d.json"
    assert main(["lmi", "design", *DESIGNS[name], "--json", str(f)]) == 0
    d = json.loads(f.read_text())
    og = load_observer_gains(f)
    sampling = Sampling(d["sampling"]["h"], d["sampling"]["substeps"])
    assert sampling.h == 1e-3 and sampling.substeps == (2 if name == "model" else 1)
    cbar = d["design"]["lipschitz"]
    rep = check_lemma1(og, cbar, sampling=sampling)
    assert rep.holds
    c5 = rep.sampled
    assert c5.rho < 1 and c5.certificate is not None
    P = np.diag(np.r_[c5.certificate.p1, c5.certificate.p2])
    t_10 = math.log(10) / (0.5 * c5.verification.decay_rate)
    F = "model" if name == "model" else "paper"
    t, e = observer_error(og, ObserverOptions(F=F, substeps=sampling.substeps))
    np.testing.assert_allclose(e[0], [DX1, DX1, DX2, DX2], atol=1e-12)  # the injected error
    after = t >= t_10
    assert after.sum() > 100  # the prediction falls inside the run
    nP = np.sqrt(np.einsum("ki,ij,kj->k", e, P, e))
    assert nP[after].max() < 0.1 * nP[0]
    n2 = np.linalg.norm(e, axis=1)
    assert n2[after].max() < 0.1 * n2[0]
    assert np.all(np.isfinite(e))  # no divergence over the run
