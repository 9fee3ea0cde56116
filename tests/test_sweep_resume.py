"""The sweep table is never lost or mixed: fingerprint, torn rows, lock, interrupts, kills."""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.sweep import SweepInterrupted, run_sweep
from symtdc.sweep.lock import HOLDER_NAME, folder_lock
from symtdc.sweep.spec import grid_cases
from symtdc.sweep.table import read_rows

BASE = Experiment.from_fields(controller="tdc", time=0.1)
NAMES = ("Mbar", "KD", "KP")
CASES = grid_cases({"KP_1": [100.0, 120.0, 140.0, 160.0, 180.0, 200.0]}, NAMES, 2)


def _sweep(out, cases=CASES, base=BASE, **kw):
    kw.setdefault("backend", "serial")
    kw.setdefault("batch", 2)
    return run_sweep(base, cases, out, progress=False, **kw)


def _cli(*args, cwd=None, **kw):
    exe = Path(sys.executable).with_name("symtdc")
    return subprocess.Popen(
        [str(exe), *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The table of an uninterrupted run."""
    out = tmp_path_factory.mktemp("reference")
    _sweep(out)
    return read_rows(out / "sweep.csv")


def _same_table(path, reference):
    rows = read_rows(path)
    assert [r["case"] for r in rows] == [r["case"] for r in reference]
    for got, want in zip(rows, reference, strict=True):
        assert got == want  # every column, as text: row for row
    with open(path, newline="") as fh:  # and nothing but whole rows on disk
        assert len(list(csv.reader(fh))) == len(reference) + 1


# -- item 1: resume checks that it is the same experiment ---------------------------------


def test_resume_against_another_experiment_is_refused_naming_what_differs(tmp_path):
    _sweep(tmp_path, CASES[:2])
    before = (tmp_path / "sweep.csv").read_bytes()
    other = Experiment.from_fields(controller="tdc", time=0.1, sets={"m": (2.0, 2.0)})
    with pytest.raises(ParameterError, match=r"another experiment.*params\.m is \[2\.0, 2\.0\]"):
        _sweep(tmp_path, CASES, base=other, resume=True)
    with pytest.raises(ParameterError, match=r"experiment\.time is 2\.0 here, 0\.1 there"):
        _sweep(
            tmp_path, CASES, base=Experiment.from_fields(controller="tdc", time=2.0), resume=True
        )
    assert (tmp_path / "sweep.csv").read_bytes() == before  # untouched
    # the same experiment with more cases: resumes, runs only the new ones
    res = _sweep(tmp_path, CASES, resume=True)
    assert (res.ran, res.skipped) == (4, 2)


def test_resume_refuses_rows_of_other_cases_and_foreign_tables(tmp_path):
    _sweep(tmp_path, CASES[:2])
    shuffled = grid_cases({"KP_1": [300.0, 100.0]}, NAMES, 2)
    with pytest.raises(ParameterError, match=r"case 0 .* has KP_1 = 100\.0, .* KP_1 = 300\.0"):
        _sweep(tmp_path, shuffled, resume=True)
    with pytest.raises(ParameterError, match="cases this sweep does not have"):
        _sweep(tmp_path, CASES[:1], resume=True)
    # a header-only table from elsewhere, with no fingerprint: refused, not reused
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "sweep.csv").write_text("case,status,diverged_at,KD\n")
    with pytest.raises(ParameterError, match="cannot be checked"):
        _sweep(foreign, CASES, resume=True)


def test_resume_cli_with_another_set_exits_2(tmp_path):
    from symtdc.cli.main import main

    out = str(tmp_path / "ch")
    common = ["sweep", "--time", "0.05", "--out", out, "--quiet", "--backend", "serial"]
    assert main([*common, "--grid", "KP=100,200"]) == 0
    table = (tmp_path / "ch" / "sweep.csv").read_bytes()
    assert main([*common, "--grid", "KP=100,200,300", "--set", "m=2,2", "--resume"]) == 2
    assert (tmp_path / "ch" / "sweep.csv").read_bytes() == table


# -- item 2: torn rows and atomic rewrites ------------------------------------------------


def test_a_torn_last_row_is_redone(tmp_path, reference):
    _sweep(tmp_path)
    path = tmp_path / "sweep.csv"
    data = path.read_bytes()
    path.write_bytes(data[: data.rfind(b",") - 3])  # a write cut by a kill
    res = _sweep(tmp_path, resume=True)
    assert (res.ran, res.skipped) == (1, 5)
    _same_table(path, reference)


def test_foreign_and_duplicate_rows_are_redone(tmp_path, reference):
    _sweep(tmp_path)
    path = tmp_path / "sweep.csv"
    lines = path.read_text().splitlines(keepends=True)
    # row of case 1 twice with different values, case 3 with a field missing, junk
    bad = lines[2].replace(",ok,", ",ok,,")
    lines = [lines[0], lines[1], lines[2], lines[2].replace("0.", "9."), *lines[3:4], bad, "x\n"]
    lines += [lines[0].replace("case", "0")]  # a row whose metrics do not parse
    path.write_text("".join(lines))
    res = _sweep(tmp_path, resume=True)
    assert res.skipped == 2  # cases 0 and 2 kept; 1 (two versions), 3, 4, 5 redone
    _same_table(path, reference)


def test_table_rewrites_are_atomic(tmp_path, monkeypatch):
    import symtdc._outputs as atomic

    _sweep(tmp_path, CASES[:4], batch=1)
    path = tmp_path / "sweep.csv"
    before = path.read_bytes()

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full_disk)
    from symtdc.sweep.table import read_table, repair

    with pytest.raises(OSError):
        repair(path, read_table(path))  # the sort at the end of an interrupted sweep
    assert path.read_bytes() == before  # the old table, whole
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []


# -- item 3: one writer per folder --------------------------------------------------------


def test_a_second_writer_is_refused_at_once_naming_the_holder(tmp_path):
    with folder_lock(tmp_path):
        info = json.loads((tmp_path / HOLDER_NAME).read_text())
        assert info["pid"] == os.getpid()
        with pytest.raises(ParameterError, match=rf"in use by another sweep \(pid {os.getpid()}"):
            _sweep(tmp_path)
    assert not (tmp_path / "sweep.csv").exists()
    _sweep(tmp_path)  # free again


def test_a_second_cli_sweep_into_a_busy_folder_exits_2(tmp_path):
    holder = _cli(
        "sweep", "--time", "600", "--grid", "KP_1=100,200", "--out", "busy", "--quiet",
        "--backend", "serial", cwd=tmp_path,
    )  # fmt: skip
    try:
        note = tmp_path / "busy" / HOLDER_NAME
        deadline = time.monotonic() + 120
        while not note.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        second = _cli(
            "sweep", "--time", "0.05", "--grid", "KP_1=100,200", "--out", "busy", "--quiet",
            "--resume", cwd=tmp_path,
        )  # fmt: skip
        _, err = second.communicate(timeout=120)
        assert second.returncode == 2, err
        assert f"pid {holder.pid}" in err and "Traceback" not in err
    finally:
        holder.kill()
        holder.communicate()


# -- item 4: Ctrl-C -----------------------------------------------------------------------


def _children(pid):
    found = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        found |= {int(x) for x in (task / "children").read_text().split()}
    return found


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_the_workers_keeps_finished_batches_and_says_so(tmp_path):
    # batches of one case, two workers: when the first row lands, two cases are in flight
    cases = tmp_path / "cases.csv"
    cases.write_text("KP_1\n100\n120\n140\n160\n")
    proc = _cli(
        "sweep", "--time", "400", "--cases", "cases.csv", "--out", "o", "--batch", "1",
        "--workers", "2", "--quiet", cwd=tmp_path,
    )  # fmt: skip
    table = tmp_path / "o" / "sweep.csv"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not (table.exists() and len(read_rows(table)) >= 1):
        time.sleep(0.05)
    assert table.exists(), proc.communicate()
    workers = _children(proc.pid)
    assert workers
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    stopped_in = time.monotonic() - t0
    assert proc.returncode == 130
    assert err.strip().splitlines() == [
        f"interrupted: {len(read_rows(table))} of 4 cases saved; rerun with --resume"
    ]
    assert not any(_alive(w) for w in workers)
    # the cases in flight needed about as long as the first one did; stopping took far less
    assert stopped_in < 5.0
    meta = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert meta["state"] == "interrupted"


def test_interrupt_in_process_raises_sweep_interrupted_with_the_batches_saved(tmp_path):
    def ctrl_c(rows):
        if rows[0].case == 2:
            raise KeyboardInterrupt

    with pytest.raises(SweepInterrupted, match="interrupted: 4 of 6 cases saved") as err:
        _sweep(tmp_path, on_batch=ctrl_c)
    assert err.value.saved == 4 and len(read_rows(tmp_path / "sweep.csv")) == 4


# -- the property: kill at random points, resume, get the uninterrupted table --------------


def _child(out, backend):
    try:
        _sweep(out, resume=True, batch=1, backend=backend, workers=2)
    except SweepInterrupted:
        os._exit(130)
    os._exit(0)


def _kill_at_random(out, rng, sig, backend):
    import multiprocessing

    proc = multiprocessing.get_context("fork").Process(target=_child, args=(out, backend))
    proc.start()
    time.sleep(rng.uniform(0.0, 1.0))
    os.kill(proc.pid, sig)
    proc.join(60)
    return proc.exitcode


@pytest.mark.skipif(not hasattr(os, "fork"), reason="kills forked children")
@pytest.mark.parametrize(
    ("seed", "how", "backend"),
    [
        (1, "SIGKILL", "serial"),
        (2, "SIGKILL", "process"),
        (3, "SIGINT", "serial"),
        (4, "SIGINT", "process"),
        (5, "torn", "serial"),
        (6, "torn", "serial"),
    ],
)
def test_killed_sweeps_resume_to_the_uninterrupted_table(tmp_path, reference, seed, how, backend):
    rng = random.Random(seed)
    path = tmp_path / "sweep.csv"
    for _ in range(3):  # up to three kills in a row, each at a random instant
        if how == "torn":
            _sweep(tmp_path, resume=True, batch=1)
            data = path.read_bytes()
            last = data.rstrip(b"\n").rfind(b"\n") + 1
            cut = rng.randrange(last, len(data) - 1)  # inside the last row
            path.write_bytes(data[:cut])
        else:
            sig = getattr(signal, how)
            _kill_at_random(tmp_path, rng, sig, backend)
        assert not any(p.suffix == ".tmp" and p.stat().st_size > 10**6 for p in tmp_path.iterdir())
    _sweep(tmp_path, resume=True)
    _same_table(path, reference)
