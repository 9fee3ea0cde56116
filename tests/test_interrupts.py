"""Interrupts keep what was done and leave nothing behind (issue 21, point 6).

Ctrl-C on ``simulate`` stops between chunks and writes the partial outputs (exit 130);
``tune`` ends with 130 and a message on SIGTERM as on Ctrl-C, as ``sweep`` does, and its
workers die with it even under ``kill -9``; a full disk during a sweep names the file and
marks the sweep failed.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from symtdc.cli.main import main
from symtdc.errors import RunInterrupted
from symtdc.experiment import Experiment

EXE = str(Path(sys.executable).with_name("symtdc"))


def _cli(args, cwd):
    return subprocess.Popen([EXE, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def _wait_for(proc, needle: str, timeout: float = 60.0) -> list[str]:
    """stderr lines up to the first containing ``needle``."""
    seen, t0 = [], time.monotonic()
    while time.monotonic() - t0 < timeout:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            break
        seen.append(line)
        if needle in line:
            return seen
    proc.kill()
    raise AssertionError(f"never saw {needle!r}: {seen}")


def test_ctrl_c_on_simulate_writes_the_partial_csv(tmp_path):
    proc = _cli(["simulate", "--time", "300", "--csv", "long.csv", "--log-every", "10"], tmp_path)
    _wait_for(proc, "t = ")  # running, a second into the horizon
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "writing the partial outputs" in err, err
    said = float(err.split("interrupted at t = ")[1].split(" s")[0])
    assert 0 < said < 300
    with open(tmp_path / "long.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert 1 < len(rows) < 30_001  # fewer rows than the whole horizon keeps
    # the last kept sample is the last multiple of log_every before the stop
    assert float(rows[-1]["t"]) == pytest.approx(said - 0.01, abs=1e-9)
    assert "wrote long.csv" in out


@pytest.fixture
def default_sigint():
    """Python's own Ctrl-C handler, whatever the test runner installed."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.mark.parametrize("compiled", [False, True], ids=["interpreted", "compiled"])
def test_an_interrupted_run_is_the_start_of_the_whole_run(default_sigint, compiled, caplog):
    """The partial result holds exactly the samples a run of that length gives."""
    exp = Experiment.from_fields(time=2000.0 if compiled else 200.0, compiled=compiled, chunk=200,
                     log_every=5)  # fmt: skip
    sent: list[str] = []

    class Interrupt(logging.Handler):  # on the run's first status line "t = ... s of ..."
        def emit(self, record: logging.LogRecord) -> None:
            msg = record.getMessage()
            if msg.startswith("t = ") and not sent:  # between chunks, a second into the run
                sent.append(msg)
                os.kill(os.getpid(), signal.SIGINT)

    caplog.set_level(logging.DEBUG, logger="symtdc.simulation.run")
    handler = Interrupt()
    logging.getLogger("symtdc").addHandler(handler)
    try:
        with pytest.raises(RunInterrupted) as info:
            exp.run()
    finally:
        logging.getLogger("symtdc").removeHandler(handler)
    part = info.value.result
    k = round(info.value.time / exp.settings.h)  # samples run
    assert 0 < k < exp.settings.samples, sent
    assert part.t.size == -(-k // 5) and part.settings["interrupted_at"] == info.value.time
    whole = Experiment.from_fields(
        time=k * exp.settings.h, compiled=compiled, chunk=200, log_every=5
    ).run()
    np.testing.assert_allclose(part.signals["q"], whole.signals["q"], rtol=0, atol=1e-12)
    for key, vals in whole.metrics.items():
        np.testing.assert_allclose(part.metrics[key], vals, rtol=1e-12, atol=1e-15)


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with open(task / "children") as fh:
            out += [int(x) for x in fh.read().split()]
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie is dead
    except FileNotFoundError:
        return False


TUNE = ["tune", "--free", "KP=100:2000", "--generations", "50", "--popsize", "6",
        "--time", "2", "--backend", "process", "--workers", "2", "--out", "t"]  # fmt: skip


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")
def test_kill_9_of_tune_leaves_no_worker(tmp_path):
    proc = _cli(TUNE, tmp_path)
    _wait_for(proc, "initial population")  # the pool's workers exist
    workers = _children(proc.pid)
    assert workers, "tune started no worker process"
    proc.kill()  # SIGKILL: no handler of the parent runs
    proc.wait(10)
    t0 = time.monotonic()
    while any(_alive(w) for w in workers) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "tune's workers outlived it"


def test_sigterm_of_tune_is_130_with_a_message_as_sweep(tmp_path):
    proc = _cli(TUNE, tmp_path)
    _wait_for(proc, "initial population")
    workers = _children(proc.pid) if sys.platform.startswith("linux") else []
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and last.startswith("symtdc: tune interrupted"), err
    assert "--resume" in last
    assert (tmp_path / "t" / "history.csv").stat().st_size > 0  # the first generation kept
    assert not any(_alive(w) for w in workers)


def test_a_full_disk_during_a_sweep_names_the_table_and_marks_it_failed(
    tmp_path, capsys, monkeypatch
):
    import symtdc.sweep.table as table

    class FullDisk:  # the table's appends fail; the small atomic files still fit
        def __getattr__(self, name):
            return getattr(os, name)

        @staticmethod
        def fsync(fd):
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(table, "os", FullDisk())
    out = tmp_path / "sw"
    args = ["sweep", "--time", "0.05", "--grid", "KP_1=100,200", "--out", str(out), "--quiet",
            "--backend", "serial"]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"cannot write {out / 'sweep.csv'}: No space left" in err[0], err
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["state"] == "failed" and "No space left" in meta["error"]
