"""Units of a gains file are read, not ignored (issue 21, "The tests"): every gain of every
controller, written with another unit, is refused naming the key and both units; and the
units the files carry are the physical ones, typed here from the control laws."""

from __future__ import annotations

import json

import pytest

from symtdc.controllers import CONTROLLER_NAMES, default_gains
from symtdc.gains_io import GainsFileError, gains_document, read_gains

#: the unit of each gain, from its place in its law (typed here, not read from the code):
#: M̄ an inertia; the TDC law's KD, KP the error dynamics' 1/s and 1/s^2; the sliding
#: laws' KS, beta rates; alpha, psi, mu pure numbers; the observer's T, L1 rates and L2 a
#: rate squared; chi, k1 what they multiply; PD + gravity's gains torques per error
LAW = {"Mbar": "kg m^2", "KS": "1/s", "beta": "1/s", "alpha": "1", "psi": "1", "mu": "1"}
OBSERVER = {"T": "1/s", "L1": "1/s", "L2": "1/s^2", "chi": "rad/s^2", "k1": "rad/s",
            "k2": "1/s", "k3": "rad^(1-gamma) s^(gamma-2)", "gamma": "1"}  # fmt: skip
UNITS = {
    "tdc": {"Mbar": "kg m^2", "KD": "1/s", "KP": "1/s^2"},
    "agsm": LAW,
    "ge": {"Mbar": "kg m^2", "KS": "1/s", "beta": "1/s", "KGE": "1/s"},
    "age": LAW,
    "velocity-free": {**LAW, **OBSERVER},
    "pd-gravity": {"KP": "N m/rad", "KD": "N m s/rad"},
}
WRONG = ("1/s", "1/s^2", "kg m^2", "1", "N m/rad")  # plausible units of other gains


def _doc(name: str) -> dict:
    return gains_document(name, default_gains(name, 2))


def _entries(doc: dict) -> dict:
    return {**doc["gains"], **doc.get("observer", {})}


def test_the_table_covers_every_controller():
    assert set(UNITS) == set(CONTROLLER_NAMES)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_files_carry_the_physical_units(name):
    assert {k: e["unit"] for k, e in _entries(_doc(name)).items()} == UNITS[name]


CASES = [(c, k) for c in UNITS for k in UNITS[c]]


@pytest.mark.parametrize(("name", "key"), CASES, ids=[f"{c}-{k}" for c, k in CASES])
def test_a_gain_in_another_unit_is_refused(name, key, tmp_path):
    doc = _doc(name)
    section = "observer" if key in doc.get("observer", {}) else "gains"
    right = doc[section][key]["unit"]
    wrong = next(u for u in WRONG if u != right)
    doc[section][key]["unit"] = wrong
    path = tmp_path / "g.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(GainsFileError) as exc:
        read_gains(path).apply(default_gains(name, 2), name)
    msg = str(exc.value)
    assert f"{section}.{key}: unit {wrong!r}, expected {right!r}" in msg and str(path) in msg
    assert "\n" not in msg


def test_the_right_units_are_taken(tmp_path):
    for name in CONTROLLER_NAMES:
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(_doc(name)))
        got = read_gains(path).apply(default_gains(name, 2), name)
        assert got == default_gains(name, 2)
