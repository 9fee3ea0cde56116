"""The cases of a sweep on the MuJoCo plant (``--plant mujoco``): one run each.

Each case is applied as on symtdc's plant (:func:`symtdc.sweep.apply.apply_case`); its
parameters, unmodeled dynamics (``unmodeled_damping`` ...), gains, initial state,
reference and sensor then make one MuJoCo run of :mod:`symtdc.simulation.mujoco_run`,
whose metrics and divergence time are the row. A case whose plant is that of the base
experiment reuses its compiled ``MjModel``.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Sequence
from functools import partial
from typing import Any

from symtdc.errors import SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.memo import Memo
from symtdc.simulation.mujoco_experiment import check_mujoco, plant_source, runner_for
from symtdc.simulation.mujoco_run import plant_for, simulate_mujoco
from symtdc.sweep.apply import apply_case
from symtdc.sweep.runner import Row, case_settings, experiment_key, invalid_row, single_row
from symtdc.sweep.spec import Case

#: (thread, experiment key) -> (controller, model, resolved, the compiled controller)
_BUILT: Memo[tuple[Any, Any, Any, Any]] = Memo("MuJoCo sweep experiments", 8)


def _built(base: Experiment, cache: str | None) -> tuple[Any, Any, Any, Any]:
    """The base experiment built once per process and thread, with one compiled
    controller whose gains and state each case sets."""

    def build() -> tuple[Any, Any, Any, Any]:
        res = base.resolve()
        check_mujoco(base, res)
        ctrl, model, res = base.build(res)
        return ctrl, model, res, runner_for(base, ctrl, cache)[0]

    # per thread: a Dask worker may run two batches at once, each needs its own state
    return _BUILT.get((threading.get_ident(), experiment_key(base)), build)


def run_mujoco_batch(
    base: Experiment, cases: Sequence[Case], *, cache: str | None = None, traces: bool = False
) -> list[Row]:
    """Rows of ``cases`` of ``base`` on its MuJoCo plant (module docstring)."""
    ctrl, model, res, runner = _built(base, cache)
    n = ctrl.n
    source = plant_source(res, base.plant.mjcf)
    plants: dict[Any, Any] = {}
    rows = []
    for case in cases:
        try:
            ci = apply_case(
                case, res.params, res.gains, n, res.settings.q0, res.settings.dq0, res.reference
            )
            options = base.plant
            if ci.unmodeled:
                um = dict(options.unmodeled)
                for term, vals in ci.unmodeled.items():
                    for old in [k for k in um if k.partition("@")[0] == term]:
                        del um[old]  # a case's payload replaces payload@BODY as well
                    um[term] = vals
                options = dataclasses.replace(options, unmodeled=um)
            settings = case_settings(res.settings, ci)
            key = (repr(ci.params.as_dict()), repr(sorted(options.unmodeled.items())))
            if key not in plants:
                plants[key] = plant_for(source, ci.params.values, options, settings)
            plant = plants[key]
        except SymtdcInputError as exc:
            rows.append(invalid_row(case, str(exc), n))
            continue
        runner.p = ci.gains.pack()  # simulate_mujoco resets the state
        reference = ci.reference or res.reference
        meta = {"model": {"name": model.name}}
        run = partial(simulate_mujoco, ctrl, runner, plant, settings, reference, meta)
        rows.append(single_row(case, run, traces))
    return rows
