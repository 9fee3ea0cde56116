"""Experiment options declared once (symtdc/options.py) and the one override applier."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from symtdc._outputs import plain, record
from symtdc.cli.args import experiment_and_file
from symtdc.cli.main import _parser
from symtdc.controllers import default_gains
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.experiment import Experiment
from symtdc.lmi.certificate import Certificate
from symtdc.options import ARM_NAMES, apply_overrides, default_of, flag_of, options_of
from symtdc.params import ArmParams
from symtdc.simulation import IntegratorOptions, SimSettings
from symtdc.simulation.plant import PlantOptions

CLASSES = (Experiment, SimSettings, IntegratorOptions)


def _parse(*argv: str):
    return _parser().parse_args(["simulate", *argv])


def test_no_options_give_the_default_experiment() -> None:
    assert experiment_and_file(_parse())[0] == Experiment()


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_every_declared_option_is_on_the_command_line(command: str) -> None:
    parser = _parser()
    sub = parser._subparsers._group_actions[0].choices[command]
    flags = {s for a in sub._actions for s in a.option_strings}
    declared = {flag_of(f) for cls in CLASSES for f, _ in options_of(cls)}
    assert declared <= flags
    assert len(declared) == sum(1 for cls in CLASSES for _ in options_of(cls))  # no clash


def test_the_command_line_defaults_are_the_fields_defaults() -> None:
    args = vars(_parse())
    for cls in CLASSES:
        for f, opt in options_of(cls):
            if opt.kind in ("value", "floats"):
                dest = flag_of(f).lstrip("-").replace("-", "_")
                default = default_of(f)
                assert args[dest] == (list(default) if isinstance(default, tuple) else default)


def test_options_read_back_into_each_layer() -> None:
    exp = experiment_and_file(
        _parse(
            "--step",
            "0.002",
            "--time",
            "0.5",
            "--substeps",
            "2",
            "--cold-start",
            "--set",
            "KP=1,2",
            "--q0",
            "0.1,0.2",
            "--integrator",
            "rk",
        )
    )[0]
    assert exp.settings.h == 0.002
    assert not hasattr(exp, "h")  # the settings stay nested
    assert exp.settings.time == 0.5
    assert exp.settings.integrator == IntegratorOptions("rk", 2)
    assert exp.warm_start is False
    assert exp.sets == {"KP": (1.0, 2.0)}
    assert exp.settings.q0 == (0.1, 0.2)


def test_settings_keywords_and_replace() -> None:
    exp = Experiment.from_fields(controller="tdc", time=2.0, substeps=8, seed=3)
    assert exp.settings == SimSettings(time=2.0, seed=3, integrator=IntegratorOptions(substeps=8))
    moved = exp.replace(dq0=(1.0, 1.0), controller="age")
    assert moved.settings.dq0 == (1.0, 1.0) and moved.settings.time == 2.0
    assert moved.controller == "age"
    with pytest.raises(TypeError, match="nope"):
        Experiment.from_fields(nope=1)
    d = exp.as_dict()
    assert d["time"] == 2.0 and d["substeps"] == 8 and d["integrator"] == "rk"
    assert Experiment.from_fields(**d) == exp  # the dict is the keywords
    # nested by hand is the same experiment; a plant by name or as as_dict() writes it
    nested = Experiment(
        controller="tdc",
        settings=SimSettings(time=2.0, seed=3, integrator=IntegratorOptions(substeps=8)),
    )
    assert nested == exp
    on = Experiment.from_fields(plant="mujoco")
    assert on.plant == PlantOptions(name="mujoco")
    assert Experiment.from_fields(plant=on.plant.as_dict()) == on


def test_resolve_names_its_result() -> None:
    res = Experiment.from_fields(controller="velocity-free", time=0.5, friction="auto").resolve()
    assert {f.name for f in dataclasses.fields(res)} >= {"gains", "params", "settings"}
    assert res.friction == "sign" and res.velocity == "observer" and res.model_spec == "printed"
    assert res.observer is not None and res.adaptive == "printed" and res.params.n == 2
    cv = Experiment.from_fields(time=0.5, integrator="cvodes").resolve()
    assert cv.friction == "tanh" and cv.observer is None  # tdc runs on measured velocity


def test_plain_and_record() -> None:
    nan = float("nan")
    assert plain({"a": (1, np.float64(2.0)), 3: np.arange(2)}) == {"a": [1, 2.0], "3": [0, 1]}
    assert plain([nan, np.inf, 1.5], finite=True) == [None, None, 1.5]
    assert plain(nan) != plain(nan)  # kept without finite=True
    cert = Certificate((1.0, 2.0), (3.0, 4.0), 0.5, source="s")
    assert record(cert) == {"P1": [1.0, 2.0], "P2": [3.0, 4.0], "sigma": 0.5,
                            "claimed_Lambda": None, "claimed_R": None, "source": "s"}  # fmt: skip
    assert Certificate.from_dict(json.loads(json.dumps(cert.as_dict()))) == cert


def test_bad_choice_names_the_flag() -> None:
    with pytest.raises(UnknownNameError, match=r"observer f \(--observer-f\): unknown name 'x'"):
        Experiment(observer_f="x").resolve()


def test_one_applier_for_gains_and_arm() -> None:
    gains, params = default_gains("tdc", 2), ArmParams.paper()
    out = apply_overrides({"KP": (1.0, 2.0), "g": (9.0,)}, gains=gains, params=params)
    assert out.gains.KP == (1.0, 2.0) and out.params.g == 9.0
    assert out.gains.KD == gains.KD and out.params.m == params.m
    # sweep spelling: one joint's entry, a broadcast scalar, and the caller's extras
    out = apply_overrides(
        {"KP_2": 7.0, "m": 3.0, "q0_1": 0.5},
        gains=gains,
        params=params,
        extra_names=("q0",),
        per_joint=True,
        broadcast=True,
    )
    assert out.gains.KP == (gains.KP[0], 7.0)
    assert out.params.m == (3.0, 3.0)
    assert out.extra == {"q0_1": 0.5}
    with pytest.raises(ParameterError, match="--set KP: expected 2 values"):
        apply_overrides({"KP": (1.0,)}, gains=gains, params=params)
    with pytest.raises(ParameterError, match="names joint 3"):
        apply_overrides({"KP_3": 1.0}, gains=gains, params=params, per_joint=True)
    with pytest.raises(ParameterError, match="no per-joint entries"):
        apply_overrides({"g_1": 1.0}, gains=gains, params=params, per_joint=True)
    with pytest.raises(UnknownNameError, match="unknown name 'Kx'"):
        apply_overrides({"Kx": (1.0,)}, gains=gains, params=params)


def test_observer_gains_alone() -> None:
    obs = default_gains("velocity-free", 2)
    out = apply_overrides({"k1": (0.5,), "T": (3.0, 4.0)}, gains=obs)
    assert out.gains.values()["k1"] == 0.5 and out.gains.values()["T"] == (3.0, 4.0)


def test_every_arm_name_sets_that_parameter_and_only_it() -> None:
    """The names --set takes for the arm are docs/models.md's symbols of eq. (48) (typed
    here, not read from the code), and each one changes exactly its own parameter."""
    assert set(ARM_NAMES) == {"m", "l", "lc", "I", "g", "Fc", "Fv"}
    base = ArmParams.default(2)
    for name in ARM_NAMES:
        old = getattr(base, name)
        new = (old * 1.5 + 0.25) if isinstance(old, float) else tuple(x * 1.5 + 0.25 for x in old)
        value = (new,) if isinstance(new, float) else new
        if name == "lc":  # lc <= l: keep it inside the link
            value = tuple(0.5 * x for x in base.l)
        got = apply_overrides({name: value}, params=base).params
        changed = [f.name for f in dataclasses.fields(ArmParams)
                   if getattr(got, f.name) != getattr(base, f.name)]  # fmt: skip
        # point masses stay at the link ends: lc follows l where it equalled it (params.py)
        assert changed == ([name, "lc"] if name == "l" else [name]), (name, changed)
