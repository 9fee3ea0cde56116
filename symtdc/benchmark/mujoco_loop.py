"""The MuJoCo loop against MuJoCo alone: a 10 s Panda run on ``--plant mujoco`` with the
compiled controller, and ``mj_step`` for the same number of steps in one call.

The loop is :func:`symtdc.simulation.mujoco_run.simulate_mujoco` as ``symtdc simulate
--plant mujoco`` runs it (sensor, compiled controller, trace, metrics, divergence
check); ``mj_step`` alone is the plant's integration only, N x substeps steps from the
same initial state under zero torque (the cost of a step does not depend on the torque
without contacts). Both are timed in CPU time, alternately, and the target is judged on
the median of the paired ratios (docs/performance.md).
"""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from symtdc.benchmark.common import wall_and_cpu


def mujoco_loop(repeats: int, cache: str | None = None, time_s: float = 10.0) -> dict[str, Any]:
    """CPU and wall times of the two, and their paired ratio (module docstring)."""
    import mujoco

    from symtdc.experiment import Experiment
    from symtdc.simulation.mujoco_experiment import plant_source, runner_for
    from symtdc.simulation.mujoco_run import plant_for, simulate_mujoco

    exp = Experiment.from_fields(robot="panda", controller="tdc", time=time_s, plant="mujoco")
    ctrl, model, res = exp.build(exp.resolve())
    plant = plant_for(plant_source(res, None), res.params.values, exp.plant, res.settings)
    runner, backend = runner_for(exp, ctrl, cache)
    meta = {"model": {"name": model.name}}
    steps = res.settings.samples * plant.substeps
    q0 = np.asarray(res.settings.q0, dtype=float)

    def loop() -> None:
        simulate_mujoco(ctrl, runner, plant, res.settings, res.reference, meta)

    def alone() -> None:
        plant.reset(q0, np.zeros(ctrl.n))
        mujoco.mj_step(plant.model, plant.data, nstep=steps)

    loop()  # warm: the controller's library loaded, the reference sampled once
    rows = []
    for _ in range(repeats):
        row = {}
        for name, fn in (("loop", loop), ("mj_step", alone)):
            row[f"{name}_s"], row[f"{name}_cpu_s"] = wall_and_cpu(fn, 1)
        rows.append(row)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    return {
        "robot": "panda",
        "controller": "tdc",
        "controller_backend": backend,
        "time_s": time_s,
        "samples": res.settings.samples,
        "mj_steps": steps,
        "integrator": exp.plant.mujoco_integrator,
        **med,
        "loop_to_mj_step_cpu_paired": statistics.median(
            r["loop_cpu_s"] / r["mj_step_cpu_s"] for r in rows
        ),
        "repeats": repeats,
    }
