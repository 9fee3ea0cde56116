"""An :class:`~symtdc.experiment.Experiment` run on the MuJoCo plant (``--plant mujoco``).

The experiment is resolved and its controller built as for symtdc's own plant; the
MuJoCo model is made from the controller's URDF (or ``--mjcf``) by
:mod:`symtdc.simulation.mujoco_plant`, and the loop of
:mod:`symtdc.simulation.mujoco_run` drives it with the compiled controller.
"""

from __future__ import annotations

from typing import Any

from symtdc.errors import ParameterError, ToolchainNotFoundError
from symtdc.simulation.mujoco_plant import PlantSource
from symtdc.simulation.mujoco_run import STATUS, CasadiController, plant_for, simulate_mujoco
from symtdc.simulation.plant import check_unmodeled, require_mujoco
from symtdc.simulation.result import SimulationResult
from symtdc.simulation.run import run_meta


def check_mujoco(exp: Any, resolved: Any) -> None:
    """What ``--plant mujoco`` needs, checked before any CasADi work: MuJoCo installed,
    a URDF model, the unmodeled terms' sizes, MuJoCo's timestep, and none of symtdc's
    own plant options (``--compiled``, ``--jit``, ``--integrator cvodes``)."""
    require_mujoco()
    if resolved.model is None:
        raise ParameterError(
            f"--plant mujoco: needs a URDF model (--robot NAME or --model urdf:PATH), got "
            f"{resolved.model_spec!r}"
        )
    check_unmodeled(exp.plant.unmodeled, resolved.model.n)
    exp.plant.substeps(resolved.settings.h, resolved.settings.integrator.substeps)
    if resolved.settings.compiled or resolved.settings.jit:
        raise ParameterError(
            "--compiled, --jit: compile symtdc's own plant and loop; with --plant mujoco the "
            "controller runs compiled anyway (symtdc.realtime), so drop them"
        )
    if resolved.settings.integrator.name != "rk":
        raise ParameterError(
            "--integrator: with --plant mujoco MuJoCo integrates (--mujoco-integrator); "
            "--integrator applies to symtdc's plant only"
        )


def plant_source(resolved: Any, mjcf: str | None) -> PlantSource:
    """The files and joints of the MuJoCo plant of a resolved experiment."""
    model = resolved.model
    spec = resolved.model_spec
    locked: tuple[str, ...] = ()
    q_locked: tuple[float, ...] = ()
    payload: str | None = None
    if spec.startswith("robot:"):
        from symtdc.models.urdf.robots import robot

        r = robot(spec.split(":", 1)[1])
        locked, q_locked, payload = r.locked, r.q_locked, r.payload_frame
    return PlantSource(str(model.source), tuple(model.joint_names), locked, q_locked, payload, mjcf)


def runner_for(exp: Any, ctrl: Any, cache: str | None, p: Any = None) -> tuple[Any, str]:
    """The controller of the loop, with gain vector ``p`` (default the controller's), and
    its kind: the compiled controller of :mod:`symtdc.realtime` where it can be built,
    else the CasADi step."""
    try:
        from symtdc.realtime import RealtimeController

        runner = RealtimeController(ctrl, cache=cache)
    except (ToolchainNotFoundError, OSError):  # no C compiler: the same step in CasADi
        return CasadiController(ctrl, p), "casadi"
    if p is not None:
        runner.p = p
    return runner, f"realtime ({runner.backend})"


def run_on_mujoco(
    exp: Any,
    resolved: Any,
    cache: str | None = None,
) -> SimulationResult:
    """Build and run ``exp`` on the MuJoCo plant; raises DivergenceError with the
    partial result like :meth:`Experiment.run`. The result's settings record is the one
    of symtdc's plant (:func:`~symtdc.simulation.run.run_meta`) with the plant's."""
    import mujoco

    check_mujoco(exp, resolved)
    ctrl, model, res = exp.build(resolved)
    STATUS.debug("building the MuJoCo plant")
    plant = plant_for(plant_source(res, exp.plant.mjcf), res.params.values, exp.plant, res.settings)
    runner, backend = runner_for(exp, ctrl, cache)
    meta = run_meta(ctrl, model, res.params, res.reference, res.settings)
    info = {"mujoco_version": mujoco.__version__, "controller_backend": backend}
    meta["plant"] = {**exp.plant.as_dict(), **info}
    return simulate_mujoco(ctrl, runner, plant, res.settings, res.reference, meta)
