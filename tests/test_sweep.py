"""Sweeps: rows equal single runs, backends agree, divergence, resume, bad specs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from symtdc.errors import DivergenceError, ParameterError, UnknownNameError
from symtdc.experiment import Experiment
from symtdc.params import ArmParams
from symtdc.sweep import run_batch, run_sweep
from symtdc.sweep.apply import add_payload, nominal_values
from symtdc.sweep.spec import Case, csv_cases, grid_cases, monte_carlo_cases, parse_grid

BASE = Experiment.from_fields(controller="tdc", time=0.3)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_sweep_row_equals_the_single_run_of_its_case():
    cases = [
        Case(0, {"m": 0.6, "KP": (150.0, 120.0)}),
        Case(1, {"payload": 0.1, "q0_2": 0.2, "seed": 3, "noise_std": 1e-4}),
        Case(2, {"reference": "0.5*sin(2*pi*t); 0.2*cos(t)", "dq0": 0.5}),
        Case(3, {"encoder_counts": 4096, "Fc_1": 0.1}),
    ]
    rows = run_batch(BASE, cases)
    singles = [
        Experiment.from_fields(
            controller="tdc", time=0.3, sets={"m": (0.6, 0.6), "KP": (150.0, 120.0)}
        ),
        Experiment.from_fields(
            controller="tdc", time=0.3, sets={"m": (0.5, 0.6)}, q0=(0.0, 0.2), seed=3,
            noise_std=1e-4,
        ),
        Experiment.from_fields(
            controller="tdc", time=0.3, reference="0.5*sin(2*pi*t); 0.2*cos(t)", dq0=(0.5, 0.5)
        ),
        Experiment.from_fields(
            controller="tdc", time=0.3, encoder_counts=4096, sets={"Fc": (0.1, 0.02)}
        ),
    ]  # fmt: skip
    for row, exp in zip(rows, singles, strict=True):
        ref = exp.run().metrics
        assert row.status == "ok"
        for k, v in ref.items():
            np.testing.assert_allclose(row.metrics[k], v, rtol=1e-12, err_msg=k)


def test_payload_is_a_point_mass_at_the_tip():
    p = ArmParams.default(2).replace(lc=(0.5, 0.4), I=(0.01, 0.02))
    q = add_payload(p, 0.3)
    m, lc, length = 0.5, 0.4, 0.8
    lc_new = (m * lc + 0.3 * length) / (m + 0.3)
    assert q.m[-1] == pytest.approx(0.8)
    assert q.lc[-1] == pytest.approx(lc_new)
    # parallel-axis theorem about the new centre of mass
    assert q.I[-1] == pytest.approx(0.02 + m * (lc - lc_new) ** 2 + 0.3 * (length - lc_new) ** 2)
    # the printed model's point mass at the link end stays there
    assert add_payload(ArmParams.paper(), 0.2).lc == ArmParams.paper().lc


def test_diverging_cases_are_rows_not_errors(tmp_path):
    # M̄ = 3 on joint 2 breaks Lemma 2: that case diverges, the others run on
    cases = grid_cases({"Mbar_2": [0.4, 3.0, 0.3]}, ("Mbar", "KD", "KP"), 2)
    with pytest.raises(DivergenceError) as err:
        Experiment.from_fields(controller="tdc", time=0.3, sets={"Mbar": (0.5, 3.0)}).run()
    res = run_sweep(BASE, cases, tmp_path, backend="serial", progress=False)
    rows = _rows(res.table)
    assert [r["status"] for r in rows] == ["ok", "diverged", "ok"]
    assert float(rows[1]["diverged_at"]) == pytest.approx(err.value.time)
    assert res.diverged == 1


def test_invalid_cases_are_marked_before_any_run():
    rows = run_batch(BASE, [Case(0, {"m": -1.0}), Case(1, {"m": 0.4})])
    assert rows[0].status.startswith("invalid: case 0: m")
    assert rows[1].status == "ok"


def test_local_and_dask_local_cluster_give_identical_rows(tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="needs dask[distributed] (the test extra installs it)"
    )
    res = BASE.resolve()
    spec = {
        "runs": 8, "seed": 5,
        "parameters": {"m": {"scale": "uniform", "low": 0.8, "high": 1.2},
                       "payload": {"dist": "uniform", "low": 0.0, "high": 0.1}},
    }  # fmt: skip
    cases = monte_carlo_cases(spec, nominal_values(res.params, res.gains), ("Mbar", "KD", "KP"), 2)
    local = run_sweep(BASE, cases, tmp_path / "local", batch=3, workers=2, progress=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cl:
        remote = run_sweep(
            BASE, cases, tmp_path / "dask", backend="dask", scheduler=cl.scheduler_address,
            batch=3, progress=False,
        )  # fmt: skip
    assert local.table.read_text() == remote.table.read_text()


def test_resume_skips_finished_cases(tmp_path):
    cases = grid_cases({"KP_1": [100.0, 150.0, 200.0, 250.0]}, ("Mbar", "KD", "KP"), 2)

    class StopError(Exception):
        pass

    def interrupt(rows):
        raise StopError

    with pytest.raises(StopError):
        run_sweep(
            BASE, cases, tmp_path, backend="serial", batch=2, progress=False, on_batch=interrupt
        )
    assert len(_rows(tmp_path / "sweep.csv")) == 2  # the first batch was kept
    with pytest.raises(ParameterError, match="--resume"):
        run_sweep(BASE, cases, tmp_path, backend="serial", progress=False)
    seen = []
    res = run_sweep(
        BASE, cases, tmp_path, backend="serial", batch=2, resume=True, progress=False,
        on_batch=lambda rows: seen.extend(r.case for r in rows),
    )  # fmt: skip
    assert seen == [2, 3] and res.skipped == 2
    assert [int(r["case"]) for r in _rows(res.table)] == [0, 1, 2, 3]
    meta = json.loads((tmp_path / "sweep.json").read_text())
    assert meta["skipped_as_finished"] == 2


def test_monte_carlo_is_deterministic_in_its_seed():
    spec = {"runs": 5, "seed": 2, "parameters": {"m": {"dist": "normal", "mean": 0.5, "std": 0.01}}}
    a = monte_carlo_cases(spec, {}, (), 2)
    b = monte_carlo_cases(spec, {}, (), 2)
    c = monte_carlo_cases(spec, {}, (), 2, seed=3)
    assert [x.changes for x in a] == [x.changes for x in b] != [x.changes for x in c]
    assert len(a[0].changes["m"]) == 2  # one draw per joint


@pytest.mark.parametrize(
    ("make", "error", "message"),
    [
        (lambda p: grid_cases({"masses": [1.0]}, (), 2), UnknownNameError, "unknown parameter"),
        (lambda p: grid_cases({}, (), 2), ParameterError, "grid is empty"),
        (lambda p: grid_cases({"m": []}, (), 2), ParameterError, "no values"),
        (lambda p: parse_grid(["m"]), ParameterError, "NAME=V1"),
        (lambda p: parse_grid(["m=1,x"]), ParameterError, "number"),
        (lambda p: grid_cases({"m_3": [1.0]}, (), 2), ParameterError, "joint 3"),
        (
            lambda p: monte_carlo_cases(
                {"runs": 3, "parameters": {"m": {"dist": "normal", "std": -0.1}}}, {}, (), 2
            ),
            ParameterError,
            "std must be >= 0",
        ),
        (
            lambda p: monte_carlo_cases({"runs": 0, "parameters": {"m": {}}}, {}, (), 2),
            ParameterError,
            "runs",
        ),
        (lambda p: csv_cases(p / "missing.csv", (), 2), ParameterError, "cannot read"),
        (lambda p: csv_cases(_write(p, b"\xff\xfe\x00bad"), (), 2), ParameterError, "readable CSV"),
        (lambda p: csv_cases(_write(p, b"m\n"), (), 2), ParameterError, "no cases"),
        (lambda p: csv_cases(_write(p, b"m,q0_7\n1,2\n"), (), 2), ParameterError, "joint 7"),
    ],
)
def test_bad_sweep_specs_get_clear_errors(tmp_path, make, error, message):
    with pytest.raises(error, match=message):
        make(tmp_path)


def _write(path, data: bytes):
    f = path / "cases.csv"
    f.write_bytes(data)
    return f


def test_sweep_cli_grid_and_bad_input(tmp_path, capsys):
    from symtdc.cli.main import main

    out = tmp_path / "s"
    args = ["sweep", "--time", "0.2", "--grid", "KP_1=100,200", "--out", str(out), "--quiet"]
    assert main([*args, "--plots"]) == 0
    assert len(_rows(out / "sweep.csv")) == 2
    assert (out / "sweep_hist.png").exists()
    assert main(args) == 2  # exists, no --resume
    assert "--resume" in capsys.readouterr().err
    assert main(["sweep", "--grid", "beta=1", "--out", str(tmp_path / "x"), "--quiet"]) == 2
