"""Run a closed loop: one call into CasADi over the whole horizon, then post-process."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from symtdc.controllers.base import Controller
from symtdc.errors import DimensionError, DivergenceError
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation.loop import ClosedLoop, SimSettings, build_closed_loop
from symtdc.simulation.result import SimulationResult, compute_metrics

#: Samples per call when a failed one-shot run is replayed to locate the failure.
REPLAY_CHUNK = 100


def simulate(
    controller: Controller,
    model: RobotModel,
    params: ArmParams | None = None,
    settings: SimSettings | None = None,
    reference: Reference | None = None,
    p: np.ndarray | None = None,
    z0: np.ndarray | None = None,
    progress: Callable[[str], None] | None = None,
) -> SimulationResult:
    """Simulate ``controller`` on ``model`` and return the result.

    Parameters
    ----------
    controller
        Any controller obeying the contract.
    model
        Plant model (its friction law must suit the integrator).
    params
        Plant parameters; the paper's arm for n = 2 by default.
    settings
        Horizon, sample time, integrator, noise ...; defaults: 10 s at h = 1 ms, rk4 x4.
    reference
        Desired trajectory; q_d = sin(2 pi t) on every joint by default.
    p
        Gain vector; the controller's default gains when ``None``.
    z0
        Initial controller memory; zeros when ``None``.
    progress
        Called with short status lines.

    Raises
    ------
    DivergenceError
        If the state goes non-finite or beyond ``settings.divergence_limit``; its
        ``result`` holds the trajectory up to the first bad sample.
    """
    settings = settings or SimSettings(h=controller.h)
    params = params or ArmParams.default(controller.n)
    reference = reference or Reference.sine(controller.n)
    if params.n != controller.n:
        raise DimensionError(
            f"params: controller has {controller.n} joints, params have {params.n}"
        )
    # a raw gain vector is validated like the gains dataclass it stands for
    pvec = controller.p if p is None else controller.gains.from_p(p).pack()
    say = progress or (lambda _msg: None)
    loop = build_closed_loop(controller, model, reference, settings)
    s0 = loop.initial_state(params, z0)
    U = loop.inputs()
    theta = params.pack()
    say(f"building horizon of {settings.samples} samples" + (" (JIT)" if settings.jit else ""))
    H = loop.horizon()
    say("running")
    try:
        S, Y = (np.asarray(a) for a in H(s0, U, pvec, theta))
        failure = None
    except RuntimeError:  # a variable-step solver gave up: locate it
        say("integrator failed; replaying in chunks to keep the partial trajectory")
        S, Y, failure = _replay(loop, s0, U, pvec, theta)
    return _finish(loop, settings, params, reference, S, Y, failure)


def _replay(
    loop: ClosedLoop, s0: np.ndarray, U: np.ndarray, p: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, str | None]:
    """Re-run in chunks of REPLAY_CHUNK samples; step through the failing chunk one
    sample at a time, so the trajectory is kept up to the sample that failed."""
    N = U.shape[1]
    S_parts: list[np.ndarray] = [np.zeros((s0.size, 0))]
    Y_parts: list[np.ndarray] = [np.zeros((loop.trace.size, 0))]
    s, k, failure = s0, 0, None
    chunk = loop.step.mapaccum("chunk", REPLAY_CHUNK)
    while k < N and failure is None:
        m = min(REPLAY_CHUNK, N - k)
        fn = chunk if m == REPLAY_CHUNK else loop.step.mapaccum("chunk", m)
        try:
            S, Y = (np.asarray(a) for a in fn(s, U[:, k : k + m], p, theta))
        except RuntimeError:
            S, Y, failure = _one_by_one(loop, s, U[:, k : k + m], p, theta, k)
        S_parts.append(S)
        Y_parts.append(Y)
        if S.shape[1]:
            s = S[:, -1]
        k += S.shape[1]
    return np.hstack(S_parts), np.hstack(Y_parts), failure


def _one_by_one(
    loop: ClosedLoop, s: np.ndarray, U: np.ndarray, p: np.ndarray, theta: np.ndarray, k0: int
) -> tuple[np.ndarray, np.ndarray, str | None]:
    S_cols = [np.zeros((s.size, 0))]
    Y_cols = [np.zeros((loop.trace.size, 0))]
    for j in range(U.shape[1]):
        try:
            sn, y = (np.asarray(a) for a in loop.step(s, U[:, j], p, theta))
        except RuntimeError as exc:
            lines = str(exc).strip().splitlines()
            t = (k0 + j) * loop.settings.h
            why = (
                f"integrator {loop.settings.integrator.name!r} failed over the sample at "
                f"t = {t:g} s ({lines[-1] if lines else 'no message'})"
            )
            return np.hstack(S_cols), np.hstack(Y_cols), why
        S_cols.append(sn)
        Y_cols.append(y)
        s = sn.ravel()
    return np.hstack(S_cols), np.hstack(Y_cols), None  # the chunk failed, its samples did not


def _finish(
    loop: ClosedLoop,
    settings: SimSettings,
    params: ArmParams,
    reference: Reference,
    S: np.ndarray,
    Y: np.ndarray,
    failure: str | None,
) -> SimulationResult:
    ctrl = loop.controller
    n = ctrl.n
    tr = loop.trace.unpack(Y)
    N = Y.shape[1]
    t = np.arange(N) * settings.h
    lim = settings.divergence_limit
    x = np.hstack([np.vstack([tr["q"].T, tr["dq"].T]), S[: 2 * n, -1:]]) if N else S[: 2 * n, :0]
    bad = ~np.isfinite(x).all(axis=0) | (np.abs(x) > lim).any(axis=0)
    if N:
        bad[:N] |= ~np.isfinite(tr["tau"]).all(axis=1)
    k_bad = int(np.argmax(bad)) if bad.any() else None
    if failure is not None and k_bad is None:
        k_bad = N  # the solver failed over the sample after the last one kept
    keep = N if k_bad is None else min(k_bad, N)
    signals = {k: tr[k][:keep] for k in ("q", "dq", "tau", "qd", "q_meas")}
    signals["e"] = signals["qd"] - signals["q"]
    z_tr = ctrl.z_layout.unpack(tr["z"][:keep].T) if ctrl.z_layout.size else {}
    meta: dict[str, Any] = {
        "controller": ctrl.describe(),
        "model": {
            "name": loop.model.name,
            "n": loop.model.n,
            "friction": loop.model.friction,
            "friction_velocity": loop.model.friction_velocity,
        },
        "params": params.as_dict(),
        "reference": reference.text,
        "simulation": settings.as_dict(),
    }
    t_bad = None if k_bad is None else float(k_bad * settings.h)
    result = SimulationResult(
        t=t[:keep],
        signals=signals,
        z=z_tr,
        z_entries=ctrl.z_layout.entry_names(),
        metrics=compute_metrics(signals["e"], signals["tau"]),
        settings=meta,
        diverged_at=t_bad,
    )
    if k_bad is not None:
        limit = f"state non-finite or beyond divergence_limit={lim:g} (|q| rad, |dq| rad/s)"
        why = failure if (failure and k_bad == N) else limit
        raise DivergenceError(
            f"{ctrl.name} on model '{loop.model.name}' diverged at t = {t_bad:.6g} s: {why}; "
            f"the partial trajectory ({keep} samples) is kept in the error's .result",
            t_bad,  # type: ignore[arg-type]
            result,
        )
    return result
