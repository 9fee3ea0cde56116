"""Run records (symtdc.simulation.run.CompiledLoop.save/load): a compiled run of a known
experiment in a new process builds nothing in CasADi, and gives the result the full path
gives, bit for bit; the record lives in its library's cache entry, listed with its
SHA-256 in the entry's manifest, and an edited entry is rebuilt, never used."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symtdc.experiment import Experiment
from symtdc.memo import clear_all
from symtdc.simulation import compiled
from symtdc.simulation import run as runmod
from symtdc.simulation.run import CompiledLoop, run_key
from symtdc.toolchain import have_tool

pytestmark = pytest.mark.skipif(not have_tool("gcc"), reason="needs gcc (compiled runs)")

#: a script run in a fresh process: the experiment's compiled run, with every way of
#: building in CasADi made to fail when argv[3] is "forbid"; prints the result's arrays
#: and what the run printed as progress
SCRIPT = """
import json, logging, sys
import numpy as np
from symtdc.experiment import Experiment
import symtdc.simulation.loop as loop, symtdc.simulation.run as run

def refuse(*a, **k):
    raise AssertionError("built the closed loop")

if sys.argv[3] == "forbid":
    loop.build_closed_loop = run.build_closed_loop = refuse
    Experiment.build = refuse
lines = []

class Lines(logging.Handler):
    def emit(self, record):
        lines.append(record.getMessage())

logging.getLogger("symtdc").addHandler(Lines())
logging.getLogger("symtdc.simulation.run").setLevel(logging.DEBUG)  # a run's status lines
exp = Experiment.from_fields(**json.loads(sys.argv[1]))
r = exp.run(cache=sys.argv[2])
arrays = {f"s_{k}": v for k, v in r.signals.items()}
arrays.update({f"z_{k}": v for k, v in r.z.items()})
arrays.update({f"m_{k}": np.array(v) for k, v in r.metrics.items()})
np.savez(sys.argv[4], t=r.t, **arrays)
print(json.dumps({"lines": lines, "settings": r.settings, "z_entries": r.z_entries}))
"""


def _run(tmp_path: Path, fields: dict, cache: Path, mode: str, tag: str) -> tuple[dict, dict]:
    out = tmp_path / f"{tag}.npz"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(fields), str(cache), mode, str(out)],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out) as z:
        arrays = {k: z[k] for k in z.files}
    return json.loads(proc.stdout.splitlines()[-1]), arrays


@pytest.mark.parametrize(
    "fields",
    [
        {"time": 0.5},
        # the observer, sensor noise (inputs sampled again, seeded) and a kept fraction
        {"controller": "velocity-free", "time": 0.5, "noise_std": 1e-4, "seed": 3, "log_every": 7},
    ],
    ids=["tdc", "velocity-free-noise"],
)
def test_a_new_process_runs_the_plan_without_building_and_gets_the_same_result(tmp_path, fields):
    cache = tmp_path / "cache"
    fields = {**fields, "compiled": True}
    cold, a = _run(tmp_path, fields, cache, "build", "cold")
    assert any("building the compiled loop" in s for s in cold["lines"])
    assert len(_plans(cache)) == 1
    warm, b = _run(tmp_path, fields, cache, "forbid", "warm")  # any build raises
    assert any("from the run plan" in s for s in warm["lines"]), warm["lines"]
    assert a.keys() == b.keys() and len(a) > 10
    for k in a:  # the same C loop on the same inputs: equal to the last bit
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert warm["settings"] == cold["settings"] and warm["z_entries"] == cold["z_entries"]


def _plans(cache: Path) -> list[Path]:
    """The run records of the cache: files of library entries, named run-<key>.json."""
    return sorted(cache.glob("??/*/run-*.json"))


@pytest.fixture
def lines(caplog):
    """The status lines a run logs (at DEBUG; the command line prints them)."""
    caplog.set_level(logging.DEBUG, logger="symtdc.simulation.run")
    caplog.clear()
    return caplog


def _said(caplog, text: str) -> bool:
    found = any(text in r.getMessage() for r in caplog.records)
    caplog.clear()
    return found


def test_another_experiment_gets_another_plan_and_the_same_one_reuses_its_own(tmp_path):
    cache = tmp_path / "c"
    a = Experiment.from_fields(time=0.2, compiled=True)
    r1 = a.run(cache=str(cache))
    assert len(_plans(cache)) == 1
    b = Experiment.from_fields(time=0.2, compiled=True, sets={"KP": (30.0, 30.0)})
    r2 = b.run(cache=str(cache))  # same library (gains are inputs), another plan
    assert len(_plans(cache)) == 2
    assert r1.metrics != r2.metrics
    assert len(list(cache.glob("??/*/manifest.json"))) == 1  # one library entry holds both
    assert _plans(cache)[0].parent == _plans(cache)[1].parent
    again = a.run(cache=str(cache))
    assert len(_plans(cache)) == 2
    assert np.array_equal(again.signals["q"], r1.signals["q"])


def test_a_corrupt_record_or_a_lost_library_means_building_again(tmp_path, lines):
    cache = tmp_path / "c"
    exp = Experiment.from_fields(time=0.2, compiled=True)
    first = exp.run(cache=str(cache))
    (path,) = _plans(cache)
    key = path.name[len("run-") : -len(".json")]
    for garbage in ("{not json", json.dumps({"format": runmod.RECORD_FORMAT}), "[]"):
        path.write_text(garbage)
        r = exp.run(cache=str(cache))
        assert _said(lines, "building the compiled loop"), garbage
        assert np.array_equal(r.signals["tau"], first.signals["tau"])
        assert json.loads(path.read_text())["format"] == runmod.RECORD_FORMAT  # saved again
    entry = path.parent
    manifest = json.loads((entry / "manifest.json").read_text())
    # replaced, not written over: this process has the library mapped, and truncating a
    # mapped file kills the process with SIGBUS when it next touches the pages
    spoiled = entry / "spoiled"
    spoiled.write_bytes(b"not a library")
    os.replace(spoiled, entry / manifest["library"])
    assert CompiledLoop.load(str(cache), key, exp.resolve().settings) is None  # hash checked
    clear_all()  # as a new process: this one keeps running the library it loaded
    again = exp.run(cache=str(cache))  # the entry is rebuilt, library and record
    assert _said(lines, "building the compiled loop")
    assert np.array_equal(again.signals["tau"], first.signals["tau"])
    assert CompiledLoop.load(str(cache), key, exp.resolve().settings) is not None


def test_the_key_covers_the_code_the_compiler_and_every_value(tmp_path, monkeypatch):
    exp = Experiment.from_fields(time=0.2, compiled=True)
    res = exp.resolve()
    base = run_key(exp.plan_material(res))
    assert run_key(exp.plan_material(res)) == base  # deterministic
    other = Experiment.from_fields(time=0.2, compiled=True, sets={"m": (0.5, 0.5000001)})
    assert run_key(other.plan_material(other.resolve())) != base  # parameters by value
    # an edited source file (its contents, not its modification time) gives another key
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(runmod, "_PACKAGE", str(pkg))
    runmod.code_identity.cache_clear()
    ident = runmod.code_identity()
    os.utime(pkg / "sub" / "a.py", ns=(1, 1))
    runmod.code_identity.cache_clear()
    assert runmod.code_identity() == ident  # touched, not changed
    (pkg / "sub" / "a.py").write_text("x = 2\n")  # the same size, another content
    runmod.code_identity.cache_clear()
    assert runmod.code_identity() != ident
    ident = runmod.code_identity()
    for name in ("b.c", "c.j2"):
        (pkg / "sub" / name).write_text("int x;\n")
        runmod.code_identity.cache_clear()
        assert runmod.code_identity() != ident
        ident = runmod.code_identity()
    # folders a run does not import; codegen and lmi are inside the package in a wheel
    for folder in ("cli", "codegen", "lmi"):
        (pkg / folder).mkdir()
        (pkg / folder / "d.py").write_text("y = 1\n")
        runmod.code_identity.cache_clear()
        assert runmod.code_identity() == ident
    monkeypatch.undo()
    runmod.code_identity.cache_clear()
    # another compiler on PATH gives another key
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "gcc").write_text("#!/bin/sh\nexit 0\n")
    (fake / "gcc").chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake}{os.pathsep}{os.environ['PATH']}")
    assert run_key(exp.plan_material(res)) != base


def test_runs_that_are_not_planned(tmp_path):
    assert (
        Experiment.from_fields(time=0.2).plan_material(Experiment.from_fields(time=0.2).resolve())
        is None
    )  # VM
    urdf = Path(__file__).parent / "data" / "paper_2link.urdf"
    exp = Experiment.from_fields(time=0.2, compiled=True, model=f"urdf:{urdf}")
    assert exp.plan_material(exp.resolve()) is None  # built from a file while resolving


def test_cli_twice_from_another_folder_with_a_relative_cache_writes_the_same_files(tmp_path):
    # what a user types: the same command twice, relative paths, default options
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "SYMTDC_CACHE_DIR"}
    outs = []
    for tag in ("a", "b"):
        cmd = [
            sys.executable, "-m", "symtdc.cli", "simulate", "--compiled", "--time", "0.3",
            "--cache-dir", "cache", "--csv", f"out/{tag}.csv", "--json", f"out/{tag}.json",
        ]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=work, env=env)
        assert proc.returncode == 0, proc.stderr
        outs.append(proc)
    assert "building the compiled loop" in outs[0].stderr
    assert "from the run plan" in outs[1].stderr
    assert outs[0].stdout.replace("a.", "b.") == outs[1].stdout  # the same metrics table
    for ext in ("csv", "json"):
        assert (work / "out" / f"a.{ext}").read_bytes() == (work / "out" / f"b.{ext}").read_bytes()
    assert _plans(work / "cache")


def _edit_one_digit(path: Path, field: str, index: int, new: float) -> None:
    """Rewrite one number of a record's ``field`` in its text, as an editor would (the
    entry's manifest is left as it was)."""
    text = path.read_text()
    doc = json.loads(text)
    old = json.dumps(doc[field])
    values = list(doc[field])
    values[index] = new
    assert old in text
    path.write_text(text.replace(old, json.dumps(values), 1))


#: one number of a record edited: the issue's KD_1 = 80 made 90, Mbar_1, a link mass, q(0)
EDITS = [("p", 2, 90.0), ("p", 0, 0.6), ("theta", 0, 0.6), ("s0", 0, 0.1)]


def test_an_edited_record_is_detected_and_rebuilt_with_the_fresh_result(tmp_path, lines):
    cache = tmp_path / "c"
    exp = Experiment.from_fields(time=0.2, compiled=True)
    fresh = exp.run(cache=str(cache))
    (path,) = _plans(cache)
    key = path.name[len("run-") : -len(".json")]
    saved = path.read_text()
    listed = json.loads((path.parent / "manifest.json").read_text())["extra"][path.name]
    assert compiled._sha256(path) == listed
    for field, index, new in EDITS:  # one library for all: only the record is edited
        _edit_one_digit(path, field, index, new)
        assert json.loads(path.read_text())[field][index] == new
        assert CompiledLoop.load(str(cache), key, exp.resolve().settings) is None  # detected
        again = exp.run(cache=str(cache))
        assert _said(lines, "building the compiled loop"), field
        assert path.read_text() == saved  # rebuilt: the record a fresh build saves
        for k in fresh.signals:
            assert np.array_equal(again.signals[k], fresh.signals[k]), (field, k)
        assert again.metrics == fresh.metrics
        assert again.settings["controller"]["gains"]["KD"] == [80.0, 60.0]


def test_a_record_whose_sizes_disagree_with_its_library_is_not_used(tmp_path):
    # even listed in the manifest with its new SHA-256: the library says what sizes it
    # was built for
    cache = tmp_path / "c"
    exp = Experiment.from_fields(time=0.2, compiled=True)
    exp.run(cache=str(cache))
    (path,) = _plans(cache)
    key = path.name[len("run-") : -len(".json")]
    doc = json.loads(path.read_text())
    settings = exp.resolve().settings
    assert CompiledLoop.load(str(cache), key, settings) is not None
    entry = path.parent
    trace = doc["layouts"]["trace"] + [["extra", 1, 1]]
    for i, bad in enumerate([
        {**doc, "s0": doc["s0"] + [0.0]},  # the state
        {**doc, "n": doc["n"] + 1},  # the inputs and the metric accumulators
        {**doc, "layouts": {**doc["layouts"], "trace": trace}},  # the trace
        {**doc, "p": doc["p"] + [0.0]},  # the gains
        {**doc, "theta": doc["theta"] + [0.0]},  # the parameters
    ]):  # fmt: skip
        assert compiled.add_extra(entry, entry.name, path.name, json.dumps(bad))
        assert CompiledLoop.load(str(cache), key, settings) is None, i


def test_a_compiled_library_edited_in_its_entry_is_rebuilt(tmp_path):
    # the other cached file that can change a result: its manifest's SHA-256 is checked
    from symtdc.simulation.compiled import compile_function
    from symtdc.simulation.loop import build_closed_loop

    ctrl, model, res = Experiment.from_fields(time=0.2).build()
    step = build_closed_loop(ctrl, model, res.reference, res.settings).step
    first = compile_function(step, tmp_path)
    manifest = json.loads((first.path / "manifest.json").read_text())
    assert set(manifest["files"]) == {manifest["library"], f"{step.name()}.c"}
    for name in manifest["files"]:  # the library's bytes, then the C source's
        data = bytearray((first.path / name).read_bytes())
        data[-1] ^= 1  # one bit of the file
        spoiled = first.path / "spoiled"
        spoiled.write_bytes(bytes(data))
        os.replace(spoiled, first.path / name)  # replaced, not written over: it is mapped
        compiled._LOADED.clear()
        again = compile_function(step, tmp_path)
        assert not again.cache_hit, name
        after = json.loads((again.path / "manifest.json").read_text())
        for f, digest in after["files"].items():
            assert compiled._sha256(again.path / f) == digest
    assert compile_function(step, tmp_path).cache_hit
