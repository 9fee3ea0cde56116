"""Gains files ("symtdc-gains/1"): round trip for every controller, and one clear error,
naming the key, for each way a file can be wrong."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from symtdc.controllers import CONTROLLER_NAMES, ObserverGains, default_gains
from symtdc.gains_io import (
    FORMAT,
    GainsFileError,
    gains_document,
    load_observer_gains,
    read_gains,
    write_gains,
)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@pytest.mark.parametrize("n", [2, 3])
def test_round_trip_keeps_every_gain_and_unit(name, n, tmp_path):
    gains = default_gains(name, n)
    # change every value so that a file that is not read cannot pass
    changed = gains.from_p(gains.pack() * 1.25)
    path = write_gains(tmp_path / "sub" / "g.json", name, changed, {"written_by": "test"})
    gf = read_gains(path)
    assert gf.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    back = gf.apply(default_gains(name, n), name)
    np.testing.assert_array_equal(back.pack(), changed.pack())
    doc = json.loads(path.read_text())
    assert doc["format"] == FORMAT and doc["joints"] == n and doc["controller"] == name
    assert ("observer" in doc) == (name == "velocity-free")
    units = {**doc["gains"], **doc.get("observer", {})}
    assert {k: e["unit"] for k, e in units.items()} == gains.units()


def _vf_file(tmp_path, edit=None, text=None):
    doc = gains_document("velocity-free", default_gains("velocity-free", 2))
    if edit is not None:
        edit(doc)
    path = tmp_path / "g.json"
    path.write_text(text if text is not None else json.dumps(doc))
    return path


def _apply(path, controller="velocity-free", n=2):
    return read_gains(path).apply(default_gains(controller, n), controller)


@pytest.mark.parametrize(
    ("edit", "controller", "n", "message"),
    [
        (None, "age", 2, "controller: the file is for 'velocity-free', not 'age'"),
        (None, "velocity-free", 3, "joints: the file has gains for 2 joints, the arm has 3"),
        (lambda d: d["observer"].update(Q={"value": 1, "unit": "1"}), None, 2, "observer.Q"),
        (lambda d: d["gains"].update(KP={"value": [1, 1], "unit": "1"}), None, 2, "gains.KP"),
        (lambda d: d["observer"].pop("L2"), None, 2, "observer.L2: missing (unit 1/s^2)"),
        (lambda d: d["gains"].pop("KS"), None, 2, "gains.KS: missing (unit 1/s)"),
        (lambda d: d["observer"].pop("gamma"), None, 2, "observer.gamma: missing"),
        (lambda d: d.pop("observer"), None, 2, "observer: missing"),
        (lambda d: d["observer"]["T"].update(unit="Hz"), None, 2, "observer.T: unit 'Hz'"),
        (lambda d: d["observer"]["T"].pop("unit"), None, 2, "observer.T: expected"),
        (lambda d: d["gains"]["Mbar"].update(value=[1, 2, 3]), None, 2, "gains.Mbar: 3 values"),
        (lambda d: d["gains"]["beta"].update(value="x"), None, 2, "gains.beta: expected a number"),
        (lambda d: d["observer"]["L1"].update(value=[-1, 1]), None, 2, "L1"),
        (lambda d: d.update(format="symtdc-gains/0"), None, 2, "format: expected"),
        (lambda d: d.update(joint=2), None, 2, "joint: unknown key"),
        (lambda d: d.update(joints=0), None, 2, "joints: expected a positive integer"),
    ],
)
def test_a_wrong_file_names_the_key(edit, controller, n, message, tmp_path):
    path = _vf_file(tmp_path, edit)
    with pytest.raises(GainsFileError) as exc:
        _apply(path, controller or "velocity-free", n)
    assert message in str(exc.value)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_values_name_the_key(bad, tmp_path):
    doc = gains_document("velocity-free", default_gains("velocity-free", 2))
    text = json.dumps(doc).replace('"k1": {"value": 0.0001', f'"k1": {{"value": {bad}')
    path = _vf_file(tmp_path, text=text)
    with pytest.raises(GainsFileError, match=r"observer\.k1: non-finite value"):
        read_gains(path)


def test_measured_velocity_controller_rejects_an_observer_section(tmp_path):
    doc = gains_document("tdc", default_gains("tdc", 2))
    doc["observer"] = gains_document("velocity-free", default_gains("velocity-free", 2))["observer"]
    path = tmp_path / "g.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(GainsFileError, match="runs on measured velocity"):
        _apply(path, "tdc")


def test_unreadable_and_non_json_files(tmp_path):
    with pytest.raises(GainsFileError, match="cannot read"):
        read_gains(tmp_path / "none.json")
    (tmp_path / "x.json").write_text("{")
    with pytest.raises(GainsFileError, match="is not JSON"):
        read_gains(tmp_path / "x.json")


def test_observer_gains_from_a_gains_file_and_from_the_older_report(tmp_path):
    obs = ObserverGains(T=(10.0, 10.0), L1=(10.32, 10.32), L2=(26.66, 26.66), chi=(1e-4,) * 2)
    gains = default_gains("velocity-free", 2).replace(**obs.values())
    new = write_gains(tmp_path / "g.json", "velocity-free", gains)
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"gains": obs.as_dict()}))
    for path in (new, old):
        assert load_observer_gains(path) == obs
