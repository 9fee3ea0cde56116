"""pd-gravity, the controller added as one file plus one table row: its torque against the
equation evaluated by hand in numpy, and the command lines it must work in unchanged."""

from __future__ import annotations

import json

import numpy as np
import pytest
from codegen_support import require_host_gcc
from numpy.testing import assert_allclose

from symtdc.cli.main import main
from symtdc.controllers import PDGravityGains, build_controller
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.params import ArmParams

from reference_dynamics import n_link_M_G, two_link_printed

# sums of a few terms of size <= 1e3 in double: rounding is ~1e-13 absolute
TOL = {"rtol": 1e-12, "atol": 1e-12}


def _step(c, z, y, r, p):
    tau, zn = c.step(z, y, r, p)
    return np.asarray(tau).ravel(), np.asarray(zn).ravel()


def _random_gains(rng, n):
    return PDGravityGains(KP=tuple(rng.uniform(0, 2000, n)), KD=tuple(rng.uniform(0, 100, n)))


def _hand(q, dq, qd, dqd, g, gravity):
    """tau = K_P (q_d - q) + K_D (dq_d - dq) + G(q)."""
    return np.asarray(g.KP) * (qd - q) + np.asarray(g.KD) * (dqd - dq) + gravity


@pytest.mark.parametrize("seed", range(5))
def test_torque_is_pd_plus_the_printed_models_gravity(seed):
    rng = np.random.default_rng(seed)
    g = _random_gains(rng, 2)
    c = build_controller("pd-gravity", gains=g)
    assert list(c.y_layout.names) == ["q", "dq"]
    q, dq, qd, dqd, ddqd = (rng.uniform(-3, 3, 2) for _ in range(5))
    z = rng.normal(size=c.z_layout.size)  # the torque history it keeps, unread by the law
    y = c.y_layout.pack({"q": q, "dq": dq})
    r = c.r_layout.pack({"qd": qd, "dqd": dqd, "ddqd": ddqd})
    tau, zn = _step(c, z, y, r, g.pack())
    arm = ArmParams.default(2)
    _, _, G, _ = two_link_printed(q, dq, m=arm.m, l=arm.l, g=arm.g)
    assert_allclose(tau, _hand(q, dq, qd, dqd, g, G), **TOL)
    assert_allclose(c.z_layout.unpack(zn)["tau_hist"].ravel(), tau, **TOL)


@pytest.mark.parametrize("seed", range(3))
def test_n_links_use_the_lagrange_gravity_and_difference_velocity(seed):
    rng = np.random.default_rng(100 + seed)
    n, h = 3, 2e-3
    g = _random_gains(rng, n)
    c = build_controller("pd-gravity", n=n, h=h, measurement="difference", gains=g)
    assert c.options["model"] == "lagrange"
    assert list(c.y_layout.names) == ["q"]
    q, q_prev, qd, dqd = (rng.uniform(-3, 3, n) for _ in range(4))
    blocks = {"tau_hist": rng.normal(size=n), "q_hist": q_prev, "primed": [1.0]}
    z = c.z_layout.pack(blocks)
    r = c.r_layout.pack({"qd": qd, "dqd": dqd, "ddqd": np.zeros(n)})
    tau, _ = _step(c, z, c.y_layout.pack({"q": q}), r, g.pack())
    arm = ArmParams.default(n)
    _, G = n_link_M_G(q, arm.m, arm.l, arm.lc, arm.I, arm.g)
    assert_allclose(tau, _hand(q, (q - q_prev) / h, qd, dqd, g, G), **TOL)


def test_nominal_model_is_the_controllers_not_the_plants():
    lagrange = build_controller("pd-gravity", model="lagrange")
    printed = build_controller("pd-gravity")
    q = np.array([0.3, -0.7])
    y, r = np.r_[q, 0, 0], np.r_[q, 0, 0, 0, 0]
    t_l, _ = _step(lagrange, lagrange.z0(), y, r, lagrange.p)
    t_p, _ = _step(printed, printed.z0(), y, r, printed.p)
    arm = ArmParams.default(2)
    assert_allclose(t_l, n_link_M_G(q, arm.m, arm.l, arm.lc, arm.I, arm.g)[1], **TOL)
    assert_allclose(t_p, two_link_printed(q, q, m=arm.m, l=arm.l, g=arm.g)[2], **TOL)


def test_the_table_row_refuses_what_pd_gravity_does_not_have():
    with pytest.raises(ParameterError, match="'measured' only"):
        build_controller("pd-gravity", velocity="observer")
    with pytest.raises(UnknownNameError, match="no adaptive law"):
        build_controller("pd-gravity", adaptive="printed")
    with pytest.raises(ParameterError, match="KP"):
        PDGravityGains(KP=(-1.0, 1.0), KD=(1.0, 1.0))


def test_simulate_and_sweep_from_the_command_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--controller", "pd-gravity", "--time", "0.5", "--quiet",
                 "--json", "run.json"]) == 0  # fmt: skip
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["settings"]["controller"]["name"] == "pd-gravity"
    assert max(run["metrics"]["e_abs_max"]) < 0.5
    args = ["sweep", "--controller", "pd-gravity", "--time", "0.2", "--quiet",
            "--grid", "KP=500,1000", "--out", "sw"]  # fmt: skip
    assert main(args) == 0, capsys.readouterr().err
    rows = (tmp_path / "sw" / "sweep.csv").read_text().strip().splitlines()
    assert len(rows) == 3  # header and two cases
    assert main(["simulate", "--controller", "pd-gravity", "--velocity", "observer"]) == 2
    assert "'measured' only" in capsys.readouterr().err


@pytest.mark.toolchain
def test_codegen_host_verify_from_the_command_line(tmp_path, monkeypatch, capsys):
    require_host_gcc()
    monkeypatch.chdir(tmp_path)
    rc = main(["codegen", "--controller", "pd-gravity", "--target", "host", "--verify",
               "--out", "pd", "--samples", "200", "--json", "pd.json"])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0, out
    assert json.loads((tmp_path / "pd.json").read_text())["verify"]["ok"]
    assert (tmp_path / "pd" / "build" / "libpd_gravity.so").is_file()
