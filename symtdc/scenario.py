"""The loop a gains file records, as the defaults of the commands that read the file.

A gains file of format 2 (:mod:`symtdc.gains_io`) carries a ``scenario``: the loop its
gains were designed, tuned or simulated on, by the keywords of
:class:`~symtdc.experiment.Experiment`. Its keys are not listed here: they are the
fields of :class:`~symtdc.experiment.Experiment`, :class:`~symtdc.simulation.SimSettings`
and :class:`~symtdc.simulation.IntegratorOptions` whose option is marked
``scenario=True`` (:class:`symtdc.options.Option`), less ``controller`` (the file's own
top-level key). A producer records the keys it knows (``lmi design`` knows h, the
observer's F and substeps, the reference and horizon, not the measurement).

A consumer takes the file's value for every key the user did not give
(:func:`with_scenario`); :func:`scenario_changes` names the keys the user gave with
another value (and the gains ``--set`` changed), and :func:`change_notice` says it in
one line::

    g.json: certified with measurement=ideal; this run uses difference
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection
from typing import Any

from symtdc._outputs import plain
from symtdc.experiment import INTEGRATOR_NAMES, Experiment
from symtdc.gains_io import GainsFile
from symtdc.options import Option, options_of, split_joint
from symtdc.simulation import IntegratorOptions, SimSettings

#: the classes whose option fields make up a scenario, in this order
CLASSES: tuple[type, ...] = (Experiment, SimSettings, IntegratorOptions)
#: ``IntegratorOptions`` field -> its Experiment keyword
_INTEGRATOR_KEYS = {field: key for key, field in INTEGRATOR_NAMES.items()}
#: keys the gains file holds elsewhere (``controller``: its top-level key)
_OWN_KEYS = frozenset({"controller"})


def scenario_options() -> dict[str, tuple[type, dataclasses.Field[Any], Option]]:
    """Every scenario key (an :class:`Experiment` keyword) with its class, field and
    option, in declaration order."""
    out = {}
    for cls in CLASSES:
        for f, opt in options_of(cls):
            if not opt.scenario:
                continue
            key = _INTEGRATOR_KEYS.get(f.name, f.name) if cls is IntegratorOptions else f.name
            if key not in _OWN_KEYS:
                out[key] = (cls, f, opt)
    return out


def gain_names(gf: GainsFile) -> frozenset[str]:
    """Names of the gains the file holds (law and observer)."""
    return frozenset(gf.law) | frozenset(gf.observer or {})


def _is_gain(name: str, gains: Collection[str]) -> bool:
    return split_joint(name)[0] in gains or name in gains


def scenario_of(exp: Experiment, resolved: Any) -> dict[str, Any]:
    """The whole scenario of a resolved experiment, for a gains file.

    The controller's own choices are written as resolved (velocity source, adaptive law,
    reference text), so the file does not depend on what a later version takes by
    default; ``sets`` keeps the arm-parameter overrides only (the gains' are in the
    file's gains).
    """
    values = exp.as_dict()
    names = resolved.gains.layout().names
    values.update(
        velocity=resolved.velocity,
        adaptive=resolved.adaptive,
        reference=resolved.reference.text,
        sets={k: x for k, x in values["sets"].items() if not _is_gain(k, names)},
    )
    return {key: plain(values[key]) for key in scenario_options()}


def with_scenario(exp: Experiment, gf: GainsFile | None, given: Collection[str]) -> Experiment:
    """``exp`` with the file's scenario for every key not in ``given`` (the keys the user
    gave); the controller is the file's unless given. The file's parameter ``sets`` stay
    under the user's (a name the user sets takes the user's value). A format-1 file, or
    none, leaves ``exp`` as it is."""
    if gf is None or gf.scenario is None:
        return exp
    fields: dict[str, Any] = {} if "controller" in given else {"controller": gf.controller}
    known = scenario_options()
    # a model source the user names replaces the file's (robot, or model and links)
    source = {"robot"} if "robot" in given else {"model", "links"} if "model" in given else set()
    skip = {"robot", "model", "links"} - source if source else set()
    for key, value in gf.scenario.items():
        if key not in known or key in skip:
            continue
        if key == "sets":
            fields["sets"] = {**{k: tuple(v) for k, v in value.items()}, **exp.sets}
        elif key not in given:
            fields[key] = tuple(value) if isinstance(value, list) else value
    return exp.replace(**fields)


def _file_gain(gf: GainsFile, name: str) -> Any:
    base, joint = split_joint(name)
    if base not in gain_names(gf):
        base, joint = name, None
    v = {**gf.law, **(gf.observer or {})}[base]
    if joint is not None and isinstance(v, tuple):
        return v[joint] if joint < len(v) else None
    return v


def _same_values(a: Any, b: Any) -> bool:
    xs = list(a) if isinstance(a, (list, tuple)) else [a]
    ys = list(b) if isinstance(b, (list, tuple)) else [b]
    if len(xs) == 1 and len(ys) > 1:
        xs = xs * len(ys)
    if len(ys) == 1 and len(xs) > 1:
        ys = ys * len(xs)
    # exact: a value read back from the JSON file is the one that was written
    return len(xs) == len(ys) and all(x == y for x, y in zip(xs, ys, strict=True))


def scenario_changes(gf: GainsFile | None, exp: Experiment) -> list[str]:
    """The keys where ``exp`` leaves the loop the file records, in the file's order:
    scenario keys with another value, arm parameters set otherwise (``sets.m``), and
    gains that ``--set`` changes from the file's (``k1``). Empty for a format-1 file,
    or when the run is the file's loop with the file's gains.

    The library function behind the one-line notice (:func:`change_notice`) and the
    re-checks of ``simulate`` and ``codegen``: a certificate the file records holds for
    this run only if this list is empty.
    """
    return [key for key, _, _ in _changed(gf, exp)]


def _changed(gf: GainsFile | None, exp: Experiment) -> list[tuple[str, Any, Any]]:
    """:func:`scenario_changes` as ``(key, file's value, run's value)`` triples."""
    if gf is None or gf.scenario is None:
        return []
    run = exp.as_dict()
    mine = run["sets"]
    out = []
    if exp.controller != gf.controller:
        out.append(("controller", gf.controller, exp.controller))
    gains = gain_names(gf)
    for key, value in gf.scenario.items():
        if key == "sets":
            for name, x in mine.items():
                if name in value and not _same_values(value[name], x):
                    out.append((f"sets.{name}", value[name], x))
                elif name not in value and not _is_gain(name, gains):
                    out.append((f"sets.{name}", None, x))
        elif key in run and run[key] != value:
            out.append((key, value, run[key]))
    for name, x in mine.items():
        if _is_gain(name, gains) and not _same_values(_file_gain(gf, name), x):
            out.append((name, _file_gain(gf, name), x))
    return out


def _text(v: Any) -> str:
    if v is None:
        return "default"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return ",".join(_text(x) for x in v)
    return str(v)


def change_notice(gf: GainsFile, exp: Experiment) -> str | None:
    """One line naming what this run changes from the file's loop, or None::

        g.json: certified with measurement=ideal; this run uses difference

    ("certified" when the file records a certificate that holds, else "recorded").
    """
    return notice_line(gf, _changed(gf, exp))


def notice_line(gf: GainsFile, changed: list[tuple[str, Any, Any]]) -> str | None:
    """The line of :func:`change_notice` for ``(key, file's value, run's value)``
    triples, or None when there are none."""
    if not changed:
        return None
    from symtdc.certificates import passed

    was = ", ".join(f"{k}={_text(a)}" for k, a, _ in changed)
    if len(changed) == 1:
        uses = _text(changed[0][2])
    else:
        uses = ", ".join(f"{k}={_text(b)}" for k, _, b in changed)
    verb = "certified" if passed(gf) else "recorded"
    return f"{gf.path}: {verb} with {was}; this run uses {uses}"
