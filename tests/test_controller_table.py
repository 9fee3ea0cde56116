"""The controller table is the one place controllers are declared: every list of
controllers the user sees (command-line choices, codegen report, help) is its keys."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from symtdc.cli.main import main
from symtdc.controllers import (
    CONTROLLER_NAMES,
    CONTROLLERS,
    BuildOptions,
    build_controller,
    default_gains,
    gains_class,
)
from symtdc.controllers.family import ObservedGains
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.experiment import Experiment


def _choices(argv, capsys):
    """The --controller choices argparse prints for an invalid name."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    found = re.search(r"choose from (.*)\)", err)
    assert found, err
    return tuple(x.strip(" '") for x in found.group(1).split(","))


@pytest.mark.parametrize("command", ["simulate", "sweep", "codegen"])
def test_command_line_choices_are_the_table(command, capsys):
    assert _choices([command, "--controller", "nope"], capsys) == tuple(CONTROLLERS)


def test_the_table_holds_the_papers_controllers_and_the_baseline():
    """Typed here from docs/controllers.md, not read from the table: the paper's TDC,
    AGSM, GE and AGE laws, the velocity-free TDC and the PD + gravity baseline."""
    assert CONTROLLER_NAMES == ("tdc", "agsm", "ge", "age", "velocity-free", "pd-gravity")
    doc = (Path(__file__).parent.parent / "docs" / "controllers.md").read_text()
    for name in CONTROLLER_NAMES:
        assert f"`{name}`" in doc, name


def test_help_and_codegen_report_default_come_from_the_rows(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name, row in CONTROLLERS.items():
        assert f"{name}: {row.summary}" in text
    with pytest.raises(SystemExit):
        main(["codegen", "report", "--help"])
    assert ",".join(CONTROLLERS) in capsys.readouterr().out.replace("\n", "").replace(" ", "")


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_each_row_builds_with_its_defaults_and_reports_them(name):
    row = CONTROLLERS[name]
    c = build_controller(name)
    assert c.name == name
    assert c.options["velocity"] == row.default_velocity
    assert c.options.get("adaptive") == row.default_adaptive
    observed = row.default_velocity == "observer"
    assert isinstance(c.gains, ObservedGains) == observed
    assert gains_class(name) is type(default_gains(name, 2)) is type(c.gains)


def test_one_check_serves_the_builder_and_the_experiment():
    for name, row in CONTROLLERS.items():
        for velocity in ("measured", "observer"):
            if velocity in row.velocities:
                assert row.choose(velocity, None)[0] == velocity
                continue
            with pytest.raises(ParameterError, match="only") as built:
                build_controller(name, velocity=velocity)
            with pytest.raises(ParameterError, match="only") as resolved:
                Experiment(controller=name, velocity=velocity).resolve()
            assert str(built.value) == str(resolved.value)
    with pytest.raises(UnknownNameError, match="adaptive law"):
        Experiment(controller="agsm", adaptive="printed").resolve()
    with pytest.raises(UnknownNameError, match="adaptive law"):
        build_controller("agsm", adaptive="printed")
    with pytest.raises(UnknownNameError, match="build option"):
        build_controller("tdc", nn=3)


def test_options_object_and_keywords_build_the_same_step():
    a = build_controller("age", BuildOptions(n=3, delay_steps=2), adaptive="plestan")
    b = build_controller("age", n=3, delay_steps=2, adaptive="plestan")
    assert a.describe() == b.describe()
    assert a.options["adaptive"] == "plestan"


def test_the_tuning_column_is_each_rows_search_space_and_docs_table():
    """The search space of ``tune`` without --free is the row's ``tuning``: every bound
    and start value names a gain of that controller, docs/tuning.md's table lists the
    same controllers in the same order with the same bounds, and ``paper --tuned``
    compares exactly those controllers."""
    from symtdc.controllers.table import TUNABLE
    from symtdc.tuning import SearchSpace, parse_free

    tuned = [name for name, row in CONTROLLERS.items() if row.tuning is not None]
    assert tuned == list(TUNABLE) == ["tdc", "agsm", "velocity-free"]
    docs = (Path(__file__).parents[1] / "docs" / "tuning.md").read_text()
    table = docs.split("## Default search spaces", 1)[1].split("\n\n", 2)[1]
    rows = [ln.split("|")[1:3] for ln in table.splitlines()[2:]]
    assert [c.strip(" `") for c, _ in rows] == tuned
    for (name, bounds), row in zip(rows, (CONTROLLERS[n] for n in tuned), strict=True):
        res = Experiment(controller=name.strip(" `")).resolve()
        names = res.gains.layout().names
        free = parse_free(row.tuning.free, names)
        SearchSpace(tuple(free), res.gains)  # every free name is a gain of the law
        assert set(dict(row.tuning.start)) <= set(names)
        for f in row.tuning.free:  # the docs' bounds, written 1–500 (10⁴ for 10000)
            lo, hi = f.split("=")[1].split(":")
            hi = "10⁴" if hi == "10000" else hi
            assert f"{lo}–{hi}" in bounds, (name, f)
