"""A closed-loop run on the MuJoCo plant, with symtdc's sensors, metrics and checks.

At sample k the sensor reads MuJoCo's state exactly as :mod:`symtdc.simulation.loop`
reads its own plant's: q through the noise and encoder model of the run's inputs u_k
(:func:`~symtdc.simulation.loop.sample_inputs`), dq as it is, and a_prev, the plant's
acceleration at the end of the last interval under the torque applied over it (one
``mj_forward`` after the interval, only when the controller's y asks for
``ddq_prev``). The controller's compiled step (:mod:`symtdc.realtime`) gives tau_k,
held over [t_k, t_k + h) as ``qfrc_applied`` through ``substeps`` MuJoCo steps. The
trace, the metrics (:mod:`symtdc.simulation.result`), the divergence check and the
result are those of :mod:`symtdc.simulation.run`.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from typing import Any

import numpy as np

from symtdc.controllers.base import Controller
from symtdc.layout import read_sensors, state_layout, trace_layout
from symtdc.reference import Reference
from symtdc.simulation.loop import SimSettings, sample_inputs
from symtdc.simulation.mujoco_plant import PlantSource, build_mujoco_model
from symtdc.simulation.plant import PlantOptions, require_mujoco
from symtdc.simulation.result import MetricAccumulator, SimulationResult
from symtdc.simulation.run import RunShape, _Clock, _finish, _finite_within, first_bad

#: a run's status lines go where :func:`~symtdc.simulation.simulate`'s go (at DEBUG: the
#: command line shows them, a library caller sees them on request)
STATUS = logging.getLogger("symtdc.simulation.run")


class MujocoPlant:
    """An ``MjModel`` and its ``MjData`` stepped by a zero-order hold of the torque.

    Parameters
    ----------
    model
        The compiled ``MjModel`` (:func:`build_mujoco_model`).
    qadr, vadr
        qpos and qvel addresses of the controller's joints, in its order.
    substeps
        MuJoCo steps per sample.
    """

    def __init__(self, model: Any, qadr: np.ndarray, vadr: np.ndarray, substeps: int) -> None:
        self.mj = require_mujoco()
        self.model = model
        self.data = self.mj.MjData(model)  # type: ignore[attr-defined]
        self.qadr, self.vadr, self.substeps = qadr, vadr, substeps

    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """Set x(0) and return the acceleration under zero torque there."""
        d = self.data
        self.mj.mj_resetData(self.model, d)  # type: ignore[attr-defined]
        d.qpos[self.qadr] = q0
        d.qvel[self.vadr] = dq0
        d.qfrc_applied[:] = 0.0
        self.mj.mj_forward(self.model, d)  # type: ignore[attr-defined]
        return d.qacc[self.vadr].copy()


class CasadiController:
    """Stand-in of :class:`symtdc.realtime.RealtimeController` (same ``reset``, ``step``,
    ``state``), calling the CasADi step Function; used where the compiled controller
    cannot be built."""

    def __init__(self, controller: Controller, p: np.ndarray | None = None) -> None:
        self.controller = controller
        self.p = controller.p if p is None else np.asarray(p, dtype=float)
        self._z = controller.z0()

    def reset(self) -> None:
        """The controller's initial memory."""
        self._z = self.controller.z0()

    @property
    def state(self) -> np.ndarray:
        """The memory z entering the next step."""
        return self._z

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """tau of one sample; advances z."""
        tau, zn = self.controller.step(self._z, y, r, self.p)
        self._z = np.asarray(zn, dtype=float).ravel()
        return np.asarray(tau, dtype=float).ravel()


def plant_for(
    source: PlantSource,
    theta: Any,
    options: PlantOptions,
    settings: SimSettings,
) -> MujocoPlant:
    """The MuJoCo plant of a run (:func:`build_mujoco_model`)."""
    m, qadr, vadr = build_mujoco_model(
        source, theta, options, settings.h, settings.integrator.substeps
    )
    return MujocoPlant(m, qadr, vadr, options.substeps(settings.h, settings.integrator.substeps))


def simulate_mujoco(
    controller: Controller,
    runner: Any,
    plant: MujocoPlant,
    settings: SimSettings,
    reference: Reference,
    meta: dict[str, Any],
) -> SimulationResult:
    """Run ``runner`` (a :class:`~symtdc.realtime.RealtimeController` or
    :class:`CasadiController` of ``controller``) on ``plant``.

    Raises
    ------
    DivergenceError
        As :func:`symtdc.simulation.simulate`: the state non-finite or beyond
        ``settings.divergence_limit``, with the partial result.
    """
    n, N = controller.n, settings.samples
    trace = trace_layout(controller)
    shape = RunShape(
        n, controller.name, meta["model"]["name"], trace,
        state_layout(n, controller.z_layout.size), controller.z_layout, settings,
    )  # fmt: skip
    q0 = np.asarray(reference.fn(0.0)[0]).ravel() if settings.q0 is None else np.array(settings.q0)
    dq0 = np.zeros(n) if settings.dq0 is None else np.array(settings.dq0)
    runner.reset()
    a_prev = plant.reset(q0, dq0)
    K = min(settings.chunk, N)
    every = settings.log_every
    acc = MetricAccumulator(n)
    cols: list[np.ndarray] = []
    tsl = {k: trace.slice(k) for k in trace.names}
    lim = settings.divergence_limit
    d = plant.data
    qadr, vadr = plant.qadr, plant.vadr
    k, k_bad = 0, None
    clock = _Clock(settings)
    STATUS.debug("running on MuJoCo")
    while k < N:
        m = min(K, N - k)
        U = sample_inputs(settings, n, reference, slice(k, k + m))
        with _quiet_warnings(plant.mj):
            Y, a_prev = _chunk(controller, runner, plant, U, trace, a_prev)
        bad = first_bad(trace, Y, lim)
        if bad is not None:
            Y = Y[:, :bad]
            k_bad = k + bad
        acc.add(Y[tsl["qd"]].T - Y[tsl["q"]].T, Y[tsl["tau"]].T)
        first = (-k) % every
        cols.append(Y[:, first::every].copy() if every > 1 else Y)
        if k_bad is not None:
            break
        k += m
        clock.tick(k)
    x_end = np.concatenate([d.qpos[qadr], d.qvel[vadr]])
    if k_bad is None and not _finite_within(x_end, lim):
        k_bad = N
    Yall = np.hstack(cols) if cols else np.zeros((trace.size, 0))
    return _finish(shape, meta, Yall, acc.state, k_bad, None)


def _chunk(
    controller: Controller,
    runner: Any,
    plant: MujocoPlant,
    U: np.ndarray,
    trace: Any,
    a_prev: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """m samples of the loop from the inputs U (:func:`~symtdc.layout.input_layout`, m
    columns): their trace columns, and the acceleration reading after the last."""
    mj, model, d = plant.mj, plant.model, plant.data
    n, m, substeps = controller.n, U.shape[1], plant.substeps
    # views of MjData's buffers (they stay put); plain slices when the joints are in order
    ordered = np.array_equal(plant.qadr, np.arange(n)) and np.array_equal(plant.vadr, np.arange(n))
    qpos, qvel, qfrc = d.qpos, d.qvel, d.qfrc_applied
    noise = U[1 : 1 + n].T.copy()
    R = U[1 + n : 1 + 4 * n].T.copy()
    quantum = float(U[-1, 0])
    Q, DQ, TAU, QM = (np.empty((m, n)) for _ in range(4))
    Z = np.empty((m, controller.z_layout.size))
    need_a = "ddq_prev" in controller.y_layout.names
    q_only = controller.y_layout.names == ("q",)
    step, forward = mj.mj_step, mj.mj_forward  # type: ignore[attr-defined]
    for j in range(m):
        if ordered:
            Q[j] = qpos
            DQ[j] = qvel
        else:
            Q[j] = qpos[plant.qadr]
            DQ[j] = qvel[plant.vadr]
        qm = QM[j]
        np.add(Q[j], noise[j], out=qm)
        if quantum > 0:
            qm[:] = quantum * np.floor(qm / quantum + 0.5)
        if q_only:
            y = qm
        else:
            y = np.concatenate(
                read_sensors(controller.y_layout, {"q": qm, "dq": DQ[j], "a_prev": a_prev})
            )
        Z[j] = runner.state
        try:
            tau = runner.step(y, R[j])
        except FloatingPointError:  # the compiled step refuses a non-finite sample
            TAU[j] = np.nan  # the divergence check stops the run here, as on symtdc's plant
            m = j + 1
            break
        TAU[j] = tau
        if ordered:
            qfrc[:] = tau
        else:
            qfrc[plant.vadr] = tau
        step(model, d, substeps)
        if need_a:
            forward(model, d)
            a_prev = d.qacc[plant.vadr].copy()
    blocks = {"q": Q, "dq": DQ, "tau": TAU, "qd": R[:, :n], "q_meas": QM, "z": Z}
    blocks = {k: v[:m] for k, v in blocks.items()}
    Y = np.vstack([blocks[f].T for f in trace.names])
    return Y, a_prev


@contextlib.contextmanager
def _quiet_warnings(mj: Any) -> Iterator[None]:
    """MuJoCo's warnings (a diverging state: "Nan, Inf or huge value in QACC") muted
    while the loop runs: the divergence check reports the run, and MuJoCo would print
    them and write MUJOCO_LOG.TXT into the working folder. The handler before is
    restored."""
    before = mj.get_mju_user_warning()
    mj.set_mju_user_warning(lambda _msg: None)
    try:
        yield
    finally:
        mj.set_mju_user_warning(before)
