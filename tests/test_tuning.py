"""``symtdc tune``: constraints as constraints, the objective, resume, backends, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.lemma2 import check_lemma2
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.tuning import Objective, SearchSpace, TuneSpec, parse_free, read_history, tune

TDC_FREE = ("Mbar=0.005:1", "KP=1:2000", "KD=1:500")


def _spec(generations: int = 3, **kw) -> TuneSpec:  # type: ignore[no-untyped-def]
    exp = Experiment.from_fields(controller="tdc", time=0.5, measurement="difference",
                     encoder_counts=4096, noise_std=3e-4, seed=1)  # fmt: skip
    return TuneSpec(exp, tuple(parse_free(TDC_FREE)), Objective({"e_rms": 1.0, "chatter": 1e-4}),
                    generations=generations, popsize=3, seed=4, **kw)  # fmt: skip


def _rows(path):  # type: ignore[no-untyped-def]
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def done(tmp_path_factory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("tune") / "a"
    return out, tune(_spec(), out, backend="serial")


def test_objective_is_the_weighted_sum_of_the_history_terms(done) -> None:  # type: ignore[no-untyped-def]
    out, res = done
    for r in _rows(out / "history.csv"):
        if r["feasible"] == "1":
            hand = float(r["e_rms"]) + 1e-4 * float(r["chatter"])
            assert float(r["objective"]) == pytest.approx(hand, rel=1e-12)
    # the best of the history is the result, and it is feasible
    feas = [float(r["objective"]) for r in _rows(out / "history.csv") if r["feasible"] == "1"]
    assert res.feasible and res.best.objective == pytest.approx(min(feas), rel=1e-12)


def test_infeasible_candidates_are_marked_not_penalised(done) -> None:  # type: ignore[no-untyped-def]
    out, res = done
    rows = _rows(out / "history.csv")
    bad = [r for r in rows if float(r["lemma2"]) > 0]
    assert bad, "the bounds reach M̄ that fail Lemma 2: some candidates must"
    # an infeasible candidate has no objective at all (inf), and was never simulated
    assert all(r["feasible"] == "0" and math.isinf(float(r["objective"])) for r in bad)
    assert all(r["e_rms"] == "nan" for r in bad)
    # independently: Lemma 2 recomputed for the tuned M̄ holds, for every failing one fails
    model, params = build_model("printed"), ArmParams.paper()
    assert check_lemma2(model, params, res.gains.values()["Mbar"], optimise=False).holds
    for r in bad[:3]:
        m = float(r["Mbar"])
        assert not check_lemma2(model, params, (m, m), optimise=False).holds


def test_an_injected_lemma1_check_binds(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A stand-in Lemma 1 that rejects KP > 100 (on a controller without an observer the
    tuner only calls it for gains with an observer, so use velocity-free's k1)."""
    exp = Experiment.from_fields(controller="velocity-free", time=0.3, measurement="difference")
    spec = TuneSpec(exp, tuple(parse_free(("Mbar=0.01:0.3", "k1=0.01:10"))), Objective(),
                    generations=2, popsize=3, seed=1)  # fmt: skip
    calls: list[float] = []

    def fake(gains):  # type: ignore[no-untyped-def]
        k1 = gains.observer.k1
        calls.append(k1)
        return (max(0.0, k1 - 1.0), "k1 > 1")

    res = tune(spec, tmp_path / "l1", lemma1=fake, backend="serial")
    assert calls and res.feasible and res.gains.observer.k1 <= 1.0  # type: ignore[attr-defined]
    rows = _rows(tmp_path / "l1" / "history.csv")
    assert any(float(r["lemma1"]) > 0 for r in rows)
    assert all(float(r["k1"]) <= 1.0 for r in rows if r["feasible"] == "1")


def test_resume_replays_without_rerunning_and_ends_the_same(done, tmp_path) -> None:  # type: ignore[no-untyped-def]
    out, full = done
    part = tmp_path / "b"
    part.mkdir()
    shutil.copy(out / "tune.json", part / "tune.json")
    lines = (out / "history.csv").read_text().splitlines(keepends=True)
    gen = [int(r["generation"]) for r in _rows(out / "history.csv")]
    keep = 1 + sum(g <= 1 for g in gen)  # header + generations 0 and 1: a kill after gen 1
    (part / "history.csv").write_text("".join(lines[:keep]) + lines[keep][:17])  # torn line
    assert len(read_history(part / "history.csv", ["Mbar", "KP", "KD"])) == keep - 1
    again = tune(_spec(), part, backend="serial", resume=True)
    assert again.best.x == full.best.x and again.best.objective == full.best.objective
    assert again.simulated < full.simulated  # the replayed generations ran nothing


def test_resume_refuses_another_spec_and_a_rerun_without_resume(done) -> None:  # type: ignore[no-untyped-def]
    out, _ = done
    with pytest.raises(ParameterError, match="--resume"):
        tune(_spec(), out, backend="serial")
    with pytest.raises(ParameterError, match="another tuning run"):
        tune(_spec(generations=5), out, backend="serial", resume=True)


def test_process_backend_gives_the_serial_result(done, tmp_path) -> None:  # type: ignore[no-untyped-def]
    _, serial = done
    proc = tune(_spec(), tmp_path / "p", backend="process", workers=2)
    assert proc.best.x == serial.best.x and proc.best.objective == serial.best.objective


def test_dask_backend_gives_the_serial_result(done, tmp_path) -> None:  # type: ignore[no-untyped-def]
    distributed = pytest.importorskip(
        "distributed", reason="needs dask[distributed] (the test extra installs it)"
    )
    _, serial = done
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cl:
        res = tune(_spec(), tmp_path / "d", backend="dask", scheduler=cl.scheduler_address)
    assert res.best.x == serial.best.x and res.best.objective == serial.best.objective


@pytest.mark.parametrize(
    ("free", "message"),
    [
        (["beta"], "NAME=LO:HI"),
        (["KP=5:1"], "LO < HI"),
        (["KP=-1:1"], "positive"),
        (["KP=1:2", "KP=1:3"], "twice"),
        (["nope=1:2"], "not a gain"),
        (["KS=1:2"], "not a gain"),
        (["KP=1:2", "KP_1=1:2"], "overlap"),
    ],
)
def test_bad_free_gains_are_input_errors(free, message) -> None:  # type: ignore[no-untyped-def]
    from symtdc.controllers import default_gains

    with pytest.raises(ParameterError, match=message):
        SearchSpace(tuple(parse_free(free)), default_gains("tdc", 2))


def test_log_scaled_search_maps_back_exactly() -> None:
    from symtdc.controllers import default_gains

    space = SearchSpace(tuple(parse_free(["KP_2=10:1000", "Mbar=0:1"])), default_gains("tdc", 2))
    assert space.bounds() == [(1.0, 3.0), (0.0, 1.0)]
    g = space.gains(np.array([2.0, 0.25]))
    assert g.values()["KP"] == (200.0, 100.0) and g.values()["Mbar"] == (0.25, 0.25)


def _cli(*args: str, cwd) -> subprocess.CompletedProcess[str]:  # type: ignore[no-untyped-def]
    cmd = [sys.executable, "-m", "symtdc.cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=600)


def test_cli_tunes_and_rechecks(tmp_path) -> None:  # type: ignore[no-untyped-def]
    r = _cli("tune", "--controller", "tdc", "--time", "0.3", "--free", "Mbar=0.01:0.6",
             "--free", "KP=10:1000", "--generations", "1", "--popsize", "3",
             "--backend", "serial", "--out", "t", "--quiet", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = tmp_path / "t"
    for name in ("gains.json", "history.csv", "convergence.png", "tune.json", "final_check.json"):
        assert (out / name).stat().st_size > 0
    gains = json.loads((out / "gains.json").read_text())
    assert gains["format"] == "symtdc-gains/2" and gains["controller"] == "tdc"
    assert gains["scenario"]["time"] == 0.3 and gains["scenario"]["measurement"] == "ideal"
    assert gains["certificates"]["lemma2"]["holds"] and "infeasible" not in gains
    assert gains["provenance"]["feasible"] and gains["provenance"]["written_by"] == "symtdc tune"
    assert json.loads((out / "final_check.json").read_text())["tde_check"]["holds"]
    # the toolkit reads the file: simulate --gains runs the tuned gains (and --save-gains
    # writes them back unchanged); the written --set options give the same gains
    tuned = json.loads((out / "tune.json").read_text())["result"]["gains"]
    sim = _cli("simulate", "--time", "0.3", "--gains", "t/gains.json", "--require-tde",
               "--save-gains", "back.json", "--quiet", cwd=tmp_path)  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    back = json.loads((tmp_path / "back.json").read_text())["gains"]
    assert {k: e["value"] for k, e in back.items()} == tuned
    sets = [a for s in gains["provenance"]["sets"] for a in ("--set", s)]
    sim = _cli("simulate", "--time", "0.3", *sets, "--save-gains", "sets.json", "--quiet",
               cwd=tmp_path)  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    assert json.loads((tmp_path / "sets.json").read_text())["gains"] == back


@pytest.mark.parametrize(
    "args",
    [
        ["--free", "KP=1"],
        ["--free", "KP=1:2", "--objective", "speed=1"],
        ["--free", "KP=1:2", "--generations", "0"],
        ["--free", "KP=1:2", "--runs", "3"],
        ["--free", "KP=1:2", "--backend", "dask"],
        ["--controller", "ge"],  # no default search space: --free is needed
    ],
)
def test_cli_bad_input_exits_2(tmp_path, args) -> None:  # type: ignore[no-untyped-def]
    r = _cli("tune", "--time", "0.1", "--out", "t", *args, cwd=tmp_path)
    assert r.returncode == 2, (args, r.stderr)
    assert r.stderr.startswith("symtdc: error:") and "Traceback" not in r.stderr
    assert not (tmp_path / "t" / "history.csv").exists()


@pytest.mark.slow  # 15 s; README's 'paper --tuned' runs as written in the slow pass too
def test_paper_tuned_quick_writes_the_table_figure_and_verdict(tmp_path) -> None:  # type: ignore[no-untyped-def]
    r = _cli("paper", "--tuned", "--quick", "--time", "1", "--out", "p", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "p"
    rows = _rows(out / "tuned.csv")
    assert {x["controller"] for x in rows} == {"tdc", "agsm", "velocity-free"}
    assert {x["gains"] for x in rows} == {"paper", "tuned"}
    tuned = [x for x in rows if x["gains"] == "tuned"]
    assert all(x["status"] == "ok" for x in tuned)
    # the tuned proposed control's observer passes Lemma 1; the paper's does not
    vf = {x["gains"]: x["Lemma 1"] for x in rows if x["controller"] == "velocity-free"}
    assert vf == {"paper": "fails", "tuned": "holds"}
    assert all(float(x["Lemma 2 worst"]) < 1 for x in tuned)
    assert (out / "pareto.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "## Tuned comparison" in report and "paper's claim" in report
    assert "[####################]" in r.stderr  # the progress bar
    for name in ("tdc", "agsm", "velocity-free"):
        assert (out / f"tune_{name}_quick" / "history.csv").exists()


def test_paper_quick_needs_tuned(tmp_path) -> None:  # type: ignore[no-untyped-def]
    r = _cli("paper", "--quick", "--out", "p", cwd=tmp_path)
    assert r.returncode == 2 and "--tuned" in r.stderr


@pytest.mark.slow
def test_velocity_free_tuning_is_certified_and_twice_as_good(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Done-when of issue 15: tuned gains pass `lmi check` and `tde check`, with J at least
    2x better than the paper's gains on the same scenario and seed (a small budget)."""
    r = _cli("tune", "--controller", "velocity-free", "--measurement", "difference",
             "--encoder-counts", "4096", "--noise-std", "3e-4", "--seed", "1", "--time", "2",
             "--objective", "e_rms=1,chatter=1e-4", "--generations", "4", "--popsize", "3",
             "--out", "vf", "--quiet", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads((tmp_path / "vf" / "tune.json").read_text())["result"]
    assert result["feasible"] and result["improvement"] >= 2.0
    assert not result["start"]["feasible"]  # the paper's observer fails Lemma 1
    lmi = _cli("lmi", "check", "--observer-gains", "vf/observer.json", cwd=tmp_path)
    assert lmi.returncode == 0, lmi.stdout + lmi.stderr
    assert "ok   condition 5: sampled-data (h = 0.001 s" in lmi.stdout  # condition 5 checked
    # the observer that runs is certified: simulate --require-lmi takes the tuned gains
    sim = _cli("simulate", "--controller", "velocity-free", "--measurement", "difference",
               "--encoder-counts", "4096", "--noise-std", "3e-4", "--seed", "1", "--time", "2",
               "--gains", "vf/gains.json", "--require-lmi", "--require-tde", "--quiet",
               cwd=tmp_path)  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    lmi = _cli("lmi", "check", "--gains", "vf/gains.json", cwd=tmp_path)
    assert lmi.returncode == 0 and "ok   condition 5" in lmi.stdout, lmi.stdout + lmi.stderr
    mbar = ",".join(repr(x) for x in result["gains"]["Mbar"])
    tde = _cli("tde", "check", "--controller", "velocity-free", "--set", f"Mbar={mbar}",
               "--time", "2", "--no-optimise", cwd=tmp_path)  # fmt: skip
    assert tde.returncode == 0, tde.stdout


def test_tune_lemma1_is_the_require_lmi_check_with_the_sampled_condition() -> None:
    """The tuner's Lemma 1 constraint is simulate --require-lmi's: issue 16's example passes
    the four printed conditions but its sampled linear part I + hA has spectral radius 1.49
    (computed here in numpy), so both refuse it; a certified set passes both."""
    from symtdc.lmi.run_check import lemma1_constraint, run_lemma1
    from symtdc.options import apply_overrides

    exp = Experiment.from_fields(controller="velocity-free", time=2.0, measurement="difference",
                     encoder_counts=4096, noise_std=3e-4, seed=1)  # fmt: skip
    res = exp.resolve()
    check = lemma1_constraint(res)
    assert "conditions 1-5" in check.rule and "h = 0.001 s" in check.rule
    bad = {"T": [10.0], "L1": [2500.0], "L2": [1000.0], "k1": [0.3]}
    good = {"T": [90.8], "L1": [210.0], "L2": [62.7], "k1": [1.17]}
    t, l1, l2, h = 10.0, 2500.0, 1000.0, exp.settings.h
    phi = np.eye(2) + h * np.array([[t - l1, 1.0], [-(t**2) - l2, -t]])
    assert max(abs(np.linalg.eigvals(phi))) == pytest.approx(1.49, abs=0.01)
    for changes, holds in ((bad, False), (good, True)):
        gains = apply_overrides(changes, gains=res.gains, broadcast=True).gains
        v, text = check(gains)
        rep = run_lemma1(dataclasses.replace(res, gains=gains))(gains)  # --require-lmi's
        refused = None if rep.holds else rep.summary()
        assert (v == 0) is holds and (refused is None) is holds, text
        if not holds:
            assert "sampled-data" in text and "sampled-data" in refused


def test_a_folder_in_use_is_refused_naming_its_holder(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """One writer per output folder (the sweep's lock): a second tune is refused at once."""
    import os

    from symtdc.sweep.lock import folder_lock

    out = tmp_path / "busy"
    out.mkdir()
    with folder_lock(out), pytest.raises(ParameterError, match=rf"in use by .*pid {os.getpid()}"):
        tune(_spec(), out, backend="serial")
    assert not (out / "history.csv").exists()
    # released: the same folder tunes
    assert tune(_spec(generations=1), out, backend="serial").feasible


def test_the_final_files_are_written_while_the_folder_is_still_locked(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """``finish`` (symtdc tune's final_check.json) runs under the lock: a second writer is
    refused while it writes, and its files join the result's."""
    from symtdc.sweep.lock import folder_lock

    out = tmp_path / "t"
    seen = []

    def finish(res):  # type: ignore[no-untyped-def]
        with pytest.raises(ParameterError, match="in use"), folder_lock(out, "tune"):
            pass
        path = res.out / "extra.json"
        path.write_text("{}")
        seen.append(res.best.objective)
        return [path]

    res = tune(_spec(generations=1), out, backend="serial", finish=finish)
    assert seen == [res.best.objective]
    assert res.files[-1] == out / "extra.json" and (out / "extra.json").exists()
    with folder_lock(out, "tune"):  # released afterwards
        pass


@pytest.mark.toolchain
def test_codegen_takes_the_tuned_gains_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """symtdc codegen --gains OUT/gains.json takes the tuned gains file as written: the
    manifest names it by its hash (h11's tests check that a file's gains are the export's)."""
    import hashlib

    from codegen_support import require_host_gcc

    require_host_gcc()
    r = _cli("tune", "--controller", "tdc", "--time", "0.3", "--free", "Mbar=0.01:0.6",
             "--generations", "1", "--popsize", "2", "--backend", "serial", "--out", "t",
             "--quiet", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    g = tmp_path / "t" / "gains.json"
    cg = _cli("codegen", "--controller", "tdc", "--gains", "t/gains.json", "--out", "cg",
              cwd=tmp_path)  # fmt: skip
    assert cg.returncode == 0, cg.stdout + cg.stderr
    manifest = json.loads((tmp_path / "cg" / "tdc.json").read_text())
    assert manifest["gains"]["sha256"] == hashlib.sha256(g.read_bytes()).hexdigest()


@pytest.mark.parametrize("compiled", [pytest.param(True, marks=pytest.mark.toolchain), False])
def test_the_objective_of_a_scored_batch_is_that_of_the_single_runs(request, tmp_path, compiled):
    """Tuning's evaluation (the sweep's batch runner, with kept traces for e_max after the
    settling time) gives the terms and the objective of the scenarios' single runs,
    computed here from their results: e_max after settling bit for bit (the same samples),
    the summed metrics to 1e-13 (a single run sums them with numpy's pairwise sums, the
    batch in sample order)."""
    from symtdc.sweep.spec import Case
    from symtdc.tuning.evaluate import score_batch

    if compiled:
        request.getfixturevalue("gcc")
    kw = {"controller": "tdc", "time": 0.4, "compiled": compiled, "noise_std": 1e-4}
    objective = Objective({"e_rms": 1.0, "e_max": 2.0, "chatter": 1e-4, "tau_peak": 1e-3}, 0.1)
    cases = [Case(0, {}), Case(1, {"KP": 150.0, "seed": 4})]
    singles = [{}, {"sets": {"KP": (150.0, 150.0)}, "seed": 4}]
    scores = score_batch(Experiment.from_fields(**kw), cases, objective.settle)
    runs = [Experiment.from_fields(**kw, **single).run(cache=str(tmp_path)) for single in singles]
    for score, r in zip(scores, runs, strict=True):
        assert score.status == "ok"
        np.testing.assert_array_equal(score.metrics["e_max"], np.abs(r["e"][r.t >= 0.1]).max(0))
    expected = {
        "e_rms": np.mean([np.sum(r.metrics["e_rms"]) for r in runs]),
        "e_max": np.mean([np.sum(np.abs(r["e"][r.t >= 0.1]).max(0)) for r in runs]),
        "chatter": np.mean([np.sum(r.metrics["tau_chatter"]) for r in runs]),
        "tau_peak": np.mean([np.sum(np.abs(r["tau"]).max(0)) for r in runs]),
    }
    terms = objective.terms([s.metrics for s in scores])
    for name, value in expected.items():
        assert terms[name] == pytest.approx(value, rel=1e-13), name
    value = sum(w * expected[k] for k, w in objective.weights.items())
    assert objective.value(terms) == pytest.approx(value, rel=1e-13)
