"""Arguments shared by the ``symtdc`` subcommands: value types, and the experiment's
options generated from its dataclass fields (:mod:`symtdc.options`)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from typing import Any

from symtdc.errors import SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.options import default_of, flag_of, options_of, parse_sets
from symtdc.simulation import IntegratorOptions, SimSettings
from symtdc.simulation.plant import PlantOptions


def floats(text: str) -> list[float]:
    """``1,2.5,3`` as a list of floats, or an argparse error naming the text."""
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def folder(text: str) -> Path:
    """An output folder; an empty text is an error (``Path('')`` would be the current one)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder, got an empty path")
    return Path(text)


def add_json_report(p: argparse.ArgumentParser) -> None:
    """``--json [PATH]``: a JSON report to PATH, or to stdout without one."""
    p.add_argument(
        "--json",
        nargs="?",
        const="-",
        default=None,
        metavar="PATH",
        help="JSON report to PATH, or to stdout when no PATH is given",
    )


def add_sets(
    p: argparse.ArgumentParser,
    help: str,
    flag: str = "--set",
    *,
    dest: str = "sets",
    metavar: str = "NAME=VALUES",
) -> None:
    """The repeatable ``--set NAME=VALUES`` option of every command (read back by
    :func:`symtdc.options.parse_sets`); ``help`` says which names it takes."""
    p.add_argument(flag, dest=dest, action="append", default=None, metavar=metavar, help=help)


def _dest(f: dataclasses.Field[Any]) -> str:
    return flag_of(f).lstrip("-").replace("-", "_")


def add_options(p: argparse.ArgumentParser, cls: type) -> None:
    """Add an argparse option for every field of dataclass ``cls`` that has an
    :class:`~symtdc.options.Option`, with the field's default."""
    for f, opt in options_of(cls):
        kw: dict[str, Any] = {"dest": _dest(f), "help": opt.help}
        if opt.kind in ("switch", "inverse"):
            kw["action"] = "store_true"
        elif opt.kind == "sets":
            add_sets(p, opt.help, flag_of(f), dest=kw["dest"], metavar=opt.metavar or "NAME=VALUES")
            continue
        else:
            default = default_of(f)
            kw.update(
                default=list(default) if isinstance(default, tuple) else default,
                type=floats if opt.kind == "floats" else opt.type,
            )
            if opt.choice_list() is not None:
                kw["choices"] = opt.choice_list()
            if opt.metavar:
                kw["metavar"] = opt.metavar
        p.add_argument(flag_of(f), **kw)


def read_options(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The field values of ``cls`` that the options of :func:`add_options` carry."""
    out: dict[str, Any] = {}
    for f, opt in options_of(cls):
        value = getattr(args, _dest(f))
        if opt.kind == "inverse":
            value = not value
        elif opt.kind == "sets":
            value = parse_sets(value or [])
        elif opt.kind == "floats" and value is not None:
            value = tuple(value)
        out[f.name] = value
    return out


def add_experiment_arguments(p: argparse.ArgumentParser) -> None:
    """The options that describe one closed-loop experiment (simulate, sweep): the fields
    of :class:`Experiment`, :class:`SimSettings` and :class:`IntegratorOptions`."""
    add_options(p, Experiment)
    add_options(p, SimSettings)
    add_options(p, IntegratorOptions)
    add_options(p, PlantOptions)
    p.add_argument(
        "--cache-dir",
        default=None,
        help="cache of compiled code; default $SYMTDC_CACHE_DIR or the platform's cache "
        "(~/.cache/symtdc on Linux)",
    )
    p.add_argument(
        "--allow-uncertified",
        action="store_true",
        help="use a gains file that is marked infeasible (a tune that found no feasible "
        "gains); without it such a file is refused with exit 3",
    )


def experiment_and_file(args: argparse.Namespace) -> tuple[Experiment, Any, list[str]]:
    """The :class:`Experiment` the options of :func:`add_experiment_arguments` describe,
    with the ``--gains`` file's scenario for every option not given, the file (or None)
    and the keys where the run leaves the file's loop (:func:`file_scenario`)."""
    with _flags_in_messages(SimSettings, IntegratorOptions):
        integrator = IntegratorOptions(**read_options(args, IntegratorOptions))
        settings = SimSettings(integrator=integrator, **read_options(args, SimSettings))
        plant = PlantOptions(**read_options(args, PlantOptions))
    exp = Experiment(settings=settings, plant=plant, **read_options(args, Experiment))
    return file_scenario(exp, args)


#: attribute of the parsed namespace that holds the dests given on the command line
GIVEN = "_given_dests"


def given_dests(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> frozenset[str]:
    """The dests of the options ``argv`` gives, parsed by ``parser`` with every default
    removed (``parser`` is changed: build one for this call)."""

    def strip(p: argparse.ArgumentParser) -> None:  # every parser, subcommands' too
        p._defaults.clear()
        for action in p._actions:
            action.default = argparse.SUPPRESS
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    strip(sub)

    strip(parser)
    return frozenset(vars(parser.parse_args(argv)))


def given_keys(args: argparse.Namespace, only: Collection[str] | None = None) -> set[str]:
    """The scenario keys (:func:`symtdc.scenario.scenario_options`) whose option the user
    gave, and ``controller`` if given; ``only`` limits them to the keys of a command
    whose other options mean something else (``tde check --step``). Without the record
    of :data:`GIVEN` (a namespace built by hand), an option counts as given when its
    value is not its default."""
    from symtdc.scenario import scenario_options

    given = getattr(args, GIVEN, None)
    out = set()
    keys = {f.name: f for f in dataclasses.fields(Experiment) if f.name == "controller"}
    keys.update({k: f for k, (_, f, _) in scenario_options().items()})
    for key, f in keys.items():
        dest = _dest(f)
        if (only is not None and key not in only) or not hasattr(args, dest):
            continue
        if given is None:  # the value as argparse holds it: a tuple default as a list
            default = default_of(f)
            plain = list(default) if isinstance(default, tuple) else default
            if getattr(args, dest) not in (None, plain):
                out.add(key)
        elif dest in given:
            out.add(key)
    return out


class InfeasibleGainsError(RuntimeError):
    """A gains file marked infeasible, used without ``--allow-uncertified`` (exit 3)."""


def check_usable(gf: Any, args: argparse.Namespace, *, check: bool = False) -> None:
    """Refuse a gains file marked infeasible unless ``--allow-uncertified``; a check
    (``check=True``: lmi check, tde check) decides about it and only says so."""
    if gf is None or gf.infeasible is None:
        return
    by = f" by {gf.written_by}" if gf.written_by else ""
    what = f"{gf.path}: marked infeasible{by} ({gf.infeasible})"
    if check:
        print(f"symtdc: note: {what}; checking it", file=sys.stderr)
        return
    if getattr(args, "allow_uncertified", False):
        print(f"symtdc: note: {what}; using it (--allow-uncertified)", file=sys.stderr)
        return
    raise InfeasibleGainsError(f"{what}; pass --allow-uncertified to use these gains anyway")


def file_scenario(
    exp: Experiment,
    args: argparse.Namespace,
    *,
    check: bool = False,
    only: Collection[str] | None = None,
) -> tuple[Experiment, Any, list[str]]:
    """``exp`` with the scenario of its gains file as the defaults of the options not
    given (:func:`symtdc.scenario.with_scenario`), the file (or None), and the keys the
    run changes (:func:`symtdc.scenario.scenario_changes`), named in one line on stderr.
    A file marked infeasible is refused (:func:`check_usable`); ``only``: see
    :func:`given_keys`."""
    from symtdc.gains_io import GainsFile, open_gains
    from symtdc.scenario import change_notice, scenario_changes, with_scenario

    path = exp.gains if exp.gains is not None else exp.observer_gains
    if path is None:
        return exp, None, []
    got = open_gains(path, "--gains" if exp.gains is not None else "--observer-gains")
    if not isinstance(got, GainsFile):
        return exp, None, []
    check_usable(got, args, check=check)
    exp = with_scenario(exp, got, given_keys(args, only))
    changes = scenario_changes(got, exp)
    line = change_notice(got, exp)
    if line is not None:
        print(f"symtdc: note: {line}", file=sys.stderr)
    return exp, got, changes


@contextlib.contextmanager
def _flags_in_messages(*classes: type) -> Iterator[None]:
    """Name the option beside the field where their spellings differ (``h (--step)``)."""
    try:
        yield
    except SymtdcInputError as exc:
        text = str(exc)
        for cls in classes:
            for f, _ in options_of(cls):
                flag = flag_of(f)
                if flag != "--" + f.name.replace("_", "-") and text.startswith(f"{f.name}:"):
                    raise type(exc)(f"{f.name} ({flag}):{text[len(f.name) + 1 :]}") from None
        raise
