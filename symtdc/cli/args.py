"""Arguments shared by the ``symtdc`` subcommands: value types, and the experiment's
options generated from its dataclass fields (:mod:`symtdc.options`)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from symtdc.errors import SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.options import default_of, flag_of, options_of
from symtdc.overrides import parse_sets
from symtdc.simulation import IntegratorOptions, SimSettings
from symtdc.simulation.plant_options import PlantOptions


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
    :func:`symtdc.overrides.parse_sets`); ``help`` says which names it takes."""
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
            add_sets(p, opt.help, flag_of(f), dest=kw["dest"], metavar=opt.metavar)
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


def experiment_from_args(args: argparse.Namespace) -> Experiment:
    """The :class:`Experiment` the options of :func:`add_experiment_arguments` describe."""
    with _flags_in_messages(SimSettings, IntegratorOptions):
        integrator = IntegratorOptions(**read_options(args, IntegratorOptions))
        settings = SimSettings(integrator=integrator, **read_options(args, SimSettings))
        plant = PlantOptions(**read_options(args, PlantOptions))
    return Experiment(settings=settings, plant=plant, **read_options(args, Experiment))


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
