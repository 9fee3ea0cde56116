"""The sampled-data closed loop, its observed step, and chunks of it as one CasADi Function.

At sample k (t_k = k h) the sensor reads the plant, the controller's step computes
tau_k, and the plant is integrated over [t_k, t_{k+1}) with tau_k held (ZOH). The
closed-loop state is s = (x, a_prev, z): plant state x = (q, dq), the acceleration
reading a_prev for the next sample, and the controller memory z; its layout, those of
the inputs and the trace, and the sensor table are in :mod:`symtdc.layout`. ``Function.mapaccum``
chains N such steps into one Function, so a 10 s run is one call into CasADi.

The simulator consumes the controller contract only: it fills y from the sensor
table by the names in the controller's y layout.

Everything that differs between runs of one structure is an input of the step, not part
of it: gains p, parameters theta, the initial state, and, per sample in u, the time, the
noise on q, the reference (q_d, q̇_d, q̈_d) and the encoder's quantum. So one compiled
step serves a whole sweep over gains, parameters, references and sensors.

The observed step (:func:`observed_step`) is the step with a run's bookkeeping inside it:
``observed(s, u, p, theta, acc, limit) -> (s_next, trace, acc_next, bad)``, one sample of
the closed loop, the running metrics after it (:func:`symtdc.simulation.result.accumulate`,
the one definition of the metrics) and ``bad`` = 1 when the sample's state is non-finite
or beyond ``limit`` (|q|, |dq|) or its torque is not finite. A bad sample is not counted:
the loops stop before it. Two loops run it over the samples of a chunk, with one
interface (``run``): :class:`~symtdc.simulation.compiled.NativeLoop` in C and
:class:`CasadiLoop` in CasADi.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from symtdc import _validate as v
from symtdc import defaults
from symtdc._outputs import record
from symtdc.controllers.base import Controller
from symtdc.errors import DimensionError, ParameterError, SymtdcInputError
from symtdc.layout import (
    Layout,
    input_layout,
    plant_state,
    read_sensors,
    state_layout,
    trace_layout,
)
from symtdc.memo import Memo
from symtdc.models.base import RobotModel
from symtdc.options import option
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation.plant import IntegratorOptions, plant_step, splits
from symtdc.simulation.result import accumulate, metric_layout
from symtdc.toolchain import have_tool

#: Flags for CasADi's JIT through the shell compiler (gcc).
JIT_OPTIONS: dict[str, object] = {
    "jit": True,
    "compiler": "shell",
    "jit_options": {"compiler": "gcc", "flags": ["-O2"], "verbose": False},
}


#: samples per independently seeded block of noise
NOISE_BLOCK = 1000


@dataclass(frozen=True)
class SimSettings:
    """Settings of one closed-loop run.

    Parameters
    ----------
    time
        Horizon (s), > 0, a whole number N = time / h of samples.
    h
        Sample time (s), > 0; must equal the controller's h.
    integrator
        How the plant is integrated over one sample.
    q0, dq0
        Initial plant state; ``None`` gives q(0) = q_d(0) and dq(0) = 0.
    noise_std
        Standard deviation (rad) of Gaussian noise added to the sampled q, >= 0.
    encoder_counts
        Counts per revolution of an encoder that quantizes the sampled q
        (step 2 pi / counts, rounding to nearest); 0 for none.
    seed
        Seed of the noise generator (numpy ``default_rng``).
    divergence_limit
        A run whose |q| or |dq| exceeds this (rad, rad/s), or goes non-finite, diverged.
    jit
        Compile the chunk Function with CasADi's JIT (gcc -O2, not cached); ``rk`` only.
    compiled
        Compile it to a cached native library (gcc -O3, :mod:`symtdc.simulation.compiled`);
        ``rk`` only. A second run of the same structure compiles nothing.
    chunk
        Samples per call into CasADi (:mod:`symtdc.simulation.run`).
    log_every
        Keep every m-th sample in the result (the metrics use all of them).
    """

    time: float = option(defaults.TIME, help="horizon (s); a whole number of samples", type=float)
    h: float = option(defaults.H, flag="--step", help="sample time h (s)", type=float)
    integrator: IntegratorOptions = field(default_factory=IntegratorOptions)
    q0: tuple[float, ...] | None = option(
        None, kind="floats", help="initial q (rad); default q_d(0)"
    )
    dq0: tuple[float, ...] | None = option(
        None, kind="floats", help="initial dq (rad/s); default 0"
    )
    noise_std: float = option(0.0, help="Gaussian noise on q (rad)", type=float)
    encoder_counts: int = option(0, help="quantize q to 2 pi / counts (0: off)", type=int)
    seed: int = option(0, help="noise seed", type=int)
    divergence_limit: float = 1e3
    jit: bool = option(
        False,
        kind="switch",
        scenario=False,
        help="compile with CasADi's JIT, gcc -O2, not cached (rk only)",
    )
    compiled: bool = option(
        False,
        kind="switch",
        scenario=False,
        help="compile with gcc -O3 into a cached library; a second run with the same "
        "structure and other gains, parameters, references or initial state compiles "
        "nothing (rk only)",
    )
    chunk: int = 1000
    log_every: int = option(
        1,
        type=int,
        scenario=False,
        help="keep every m-th sample in the outputs (metrics still use every sample)",
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "h", v.scalar("h", self.h, sign="positive"))
        object.__setattr__(self, "time", v.scalar("time", self.time, sign="positive"))
        if self.time < self.h:
            raise ParameterError(f"time: must be at least one sample h={self.h}, got {self.time}")
        ratio = self.time / self.h
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ParameterError(
                f"time: must be a whole number of samples h={self.h:g} s, got time={self.time:g} s "
                f"(time/h = {ratio:.6g})"
            )
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, (int, np.integer))
            or self.seed < 0
        ):
            raise ParameterError(f"seed: expected an integer >= 0, got {self.seed!r}")
        if self.q0 is not None:
            object.__setattr__(self, "q0", v.vector("q0", self.q0))
        if self.dq0 is not None:
            object.__setattr__(self, "dq0", v.vector("dq0", self.dq0))
        v.scalar("noise_std", self.noise_std, sign="nonnegative")
        if self.encoder_counts != 0:
            v.positive_int("encoder_counts", self.encoder_counts)
        v.scalar("divergence_limit", self.divergence_limit, sign="positive")
        for flag in ("jit", "compiled"):
            if getattr(self, flag) and self.integrator.name != "rk":
                raise ParameterError(
                    f"{flag}: only the 'rk' integrator can be compiled, "
                    f"got {self.integrator.name!r}"
                )
        if self.jit and self.compiled:
            raise ParameterError("jit and compiled: choose one")
        object.__setattr__(self, "chunk", v.positive_int("chunk", self.chunk))
        object.__setattr__(self, "log_every", v.positive_int("log_every", self.log_every))

    @property
    def samples(self) -> int:
        """Number of samples N."""
        return round(self.time / self.h)

    def check_compiler(self) -> None:
        """Refuse a ``jit`` or ``compiled`` run when gcc is not on PATH (asked where the
        code is compiled, not when the settings are made)."""
        for flag in ("jit", "compiled"):
            if getattr(self, flag) and not have_tool("gcc"):
                raise ParameterError(f"{flag}: needs gcc on PATH (Debian package 'gcc')")

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view: the fields (:func:`symtdc._outputs.record`), N after h, and
        the integrator's in place of it (``substeps`` for ``rk`` only)."""
        opts, rest = self.integrator, record(self)
        head = {"time": rest.pop("time"), "h": rest.pop("h"), "samples": self.samples}
        del rest["integrator"]
        substeps = opts.substeps if opts.name == "rk" else None
        return {**head, "integrator": opts.name, "substeps": substeps,
                "abstol": opts.abstol, "reltol": opts.reltol, **rest}  # fmt: skip


@dataclass(frozen=True)
class ClosedLoop:
    """A controller, a plant and a reference wired into one sampled-data step.

    Attributes
    ----------
    step
        ``step(s, u, p, theta) -> (s_next, trace)`` with u = (t_k, noise_k).
    """

    controller: Controller
    model: RobotModel
    reference: Reference
    settings: SimSettings
    step: ca.Function

    @property
    def key(self) -> tuple[str, str, float, IntegratorOptions, bool]:
        """The values the step is built from (:func:`step_key`)."""
        return step_key(self.controller, self.model, self.settings)

    @property
    def trace(self) -> Layout:
        """Layout of the trace column."""
        return trace_layout(self.controller)

    @property
    def state(self) -> Layout:
        """Layout of the closed-loop state s."""
        return state_layout(self.controller.n, self.controller.z_layout.size)

    def plant_state(self, s: np.ndarray) -> np.ndarray:
        """x = (q, dq) of a state s, or of each column of a (size, B) array of states."""
        return plant_state(self.state, s)

    def initial_state(
        self,
        params: ArmParams,
        z0: np.ndarray | None = None,
        *,
        q0: object = None,
        dq0: object = None,
        reference: Reference | None = None,
    ) -> np.ndarray:
        """s_0: x(0), the acceleration reading before the first sample, and z_0.

        The reading a_prev(0) is the plant's acceleration at x(0) under zero torque, the
        torque the zeroed memory says was applied before t = 0. ``q0``, ``dq0`` and
        ``reference`` override the settings' and the loop's (a sweep's case).
        """
        out = self.initial_states([(params, q0, dq0, reference)], z0)[0]
        if isinstance(out, Exception):
            raise out
        return out

    def initial_states(
        self,
        cases: Sequence[tuple[ArmParams, object, object, Reference | None]],
        z0: np.ndarray | None = None,
    ) -> list[np.ndarray | SymtdcInputError]:
        """:meth:`initial_state` of each ``(params, q0, dq0, reference)``, with one call
        of M and of the forward dynamics for all of them; a case whose q0 or dq0 has the
        wrong size, or whose M(q0) is not positive definite, gives its error instead."""
        n = self.controller.n
        z = self.controller.z0() if z0 is None else np.asarray(z0, dtype=float)
        if z.size != self.controller.z_layout.size:
            raise DimensionError(
                f"z0: expected {self.controller.z_layout.size} values, got {z.size}"
            )
        qd0s: dict[int, np.ndarray] = {}
        out: list[np.ndarray | SymtdcInputError] = []
        rows: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        for j, (params, q0, dq0, reference) in enumerate(cases):
            ref = reference or self.reference
            if id(ref) not in qd0s:
                qd0s[id(ref)] = np.asarray(ref.fn(0.0)[0]).ravel()
            q0 = self.settings.q0 if q0 is None else q0
            dq0 = self.settings.dq0 if dq0 is None else dq0
            q0 = qd0s[id(ref)] if q0 is None else np.asarray(q0, dtype=float).ravel()
            dq0 = np.zeros(n) if dq0 is None else np.asarray(dq0, dtype=float).ravel()
            bad = [(k, v.size) for k, v in (("q0", q0), ("dq0", dq0)) if v.size != n]
            out.append(
                DimensionError(f"{bad[0][0]}: expected {n} values (one per joint), got {bad[0][1]}")
                if bad
                else z
            )
            if not bad:
                rows.append((j, q0, dq0, params.pack()))
        if not rows:
            return out
        Q0, DQ0, TH = (np.column_stack([r[i] for r in rows]) for i in (1, 2, 3))
        B = len(rows)
        M, fd = (
            (self.model.M, self.model.fd) if B == 1 else (self.model.M.map(B), self.model.fd.map(B))
        )
        Ms = np.asarray(M(Q0, TH)).reshape(n, B, n).transpose(1, 0, 2)
        eig = np.linalg.eigvalsh(Ms)
        A0 = np.asarray(fd(Q0, DQ0, np.zeros((n, B)), TH)).reshape(n, B)
        lay = state_layout(n, z.size)
        for b, (j, q0, dq0, _) in enumerate(rows):
            if eig[b, 0] <= 1e-12 * max(eig[b, -1], 1e-300):
                params = cases[j][0]
                out[j] = ParameterError(
                    f"M(q0) is not positive definite (eigenvalues {eig[b].tolist()}): with "
                    f"these parameters ({params.as_dict()}) some link has no inertia about "
                    "its joint"
                )
            else:
                out[j] = lay.pack({"q": q0, "dq": dq0, "a_prev": A0[:, b], "z": z})
        return out

    def inputs(
        self, samples: slice | None = None, *, reference: Reference | None = None, **given: Any
    ) -> np.ndarray:
        """Per-sample inputs u_k of this loop (:func:`sample_inputs`, whose keywords
        ``given`` are)."""
        ref = reference or self.reference
        return sample_inputs(self.settings, self.controller.n, ref, samples, **given)


def sample_inputs(
    settings: SimSettings,
    n: int,
    reference: Reference,
    samples: slice | None = None,
    *,
    seed: int | None = None,
    noise_std: float | None = None,
    encoder_counts: int | None = None,
    reference_values: np.ndarray | None = None,
) -> np.ndarray:
    """Per-sample inputs u_k (:func:`input_layout`) of a run of ``settings`` on ``n``
    joints, shape (5 n + 2, N), seeded; numpy only, no closed loop needed.

    ``samples`` selects a range of k; the noise of sample k does not depend on it.
    ``seed``, ``noise_std`` and ``encoder_counts`` override the settings' (a sweep's
    case); ``reference_values`` gives the reference samples precomputed.
    """
    N = settings.samples
    seed = settings.seed if seed is None else seed
    std = settings.noise_std if noise_std is None else noise_std
    ks = range(N)[samples] if samples is not None else range(N)
    k = np.arange(ks.start, ks.stop, ks.step)
    t = k * settings.h
    noise = np.zeros((n, k.size))
    if std > 0 and k.size:
        # one generator per block of NOISE_BLOCK samples, seeded by (seed, block): the
        # noise of sample k does not depend on how the horizon is cut into chunks
        for b in range(k.min() // NOISE_BLOCK, k.max() // NOISE_BLOCK + 1):
            rng = np.random.default_rng([seed, b])
            block = rng.normal(0.0, std, (n, NOISE_BLOCK))
            sel = (k // NOISE_BLOCK) == b
            noise[:, sel] = block[:, k[sel] % NOISE_BLOCK]
    counts = settings.encoder_counts if encoder_counts is None else encoder_counts
    quantum = np.full((1, k.size), 2 * math.pi / counts if counts else 0.0)
    rv = reference_samples(reference, t) if reference_values is None else reference_values
    return np.vstack([t, noise, rv, quantum])


def reference_samples(reference: Reference, t: np.ndarray) -> np.ndarray:
    """(3 n, N) array of q_d, q̇_d, q̈_d at the times t (:meth:`Reference.sample`)."""
    return reference.sample(t)


def value_key(obj: Controller | RobotModel | Reference) -> str:
    """SHA-256 of what a controller, a model or a reference is made of: each field's name
    and value, a CasADi Function serialized; a controller's gains aside (they are the
    input p of its step). Computed once per object and kept in its ``__dict__`` (they are
    frozen: what they are made of does not change), so equal objects built apart share
    their cached steps and libraries."""
    got = obj.__dict__.get("_value_key")
    if got is None:
        h = hashlib.sha256(type(obj).__qualname__.encode())
        for f in dataclasses.fields(obj):
            if f.name == "gains":
                continue
            v = getattr(obj, f.name)
            h.update(f"\0{f.name}=".encode())
            h.update((v.serialize() if isinstance(v, ca.Function) else repr(v)).encode())
        got = obj.__dict__["_value_key"] = h.hexdigest()
    return str(got)


def step_key(
    controller: Controller, model: RobotModel, settings: SimSettings
) -> tuple[str, str, float, IntegratorOptions, bool]:
    """The values a closed-loop step is built from: controller, model, h, integrator, and
    whether the plant's sample is split into calls (:func:`~symtdc.simulation.plant.splits`)."""
    return (
        value_key(controller), value_key(model), settings.h, settings.integrator,
        splits(model, settings.integrator),
    )  # fmt: skip


#: built closed-loop steps by :func:`step_key`
_STEPS: Memo[ca.Function] = Memo("closed-loop steps", 16)


def build_closed_loop(
    controller: Controller,
    model: RobotModel,
    reference: Reference,
    settings: SimSettings,
) -> ClosedLoop:
    """Wire a contract controller to a plant model and a reference.

    The step depends only on the controller, the model, h and the integrator; it is built
    once per such structure in a process (by their values, :func:`value_key`; the 16 most
    recent are kept), so a run that changes gains, parameters, reference, horizon, noise
    or initial state reuses it.

    Raises
    ------
    DimensionError
        If the joint counts of controller, model and reference differ.
    ParameterError
        If the controller was built for another sample time than ``settings.h``.
    """
    n = controller.n
    if model.n != n or reference.n != n:
        raise DimensionError(
            f"joint counts differ: controller {n}, model {model.n}, reference {reference.n}"
        )
    if not math.isclose(controller.h, settings.h, rel_tol=1e-12):
        raise ParameterError(
            f"h: controller {controller.name!r} was built for h={controller.h}, "
            f"settings ask for h={settings.h}"
        )
    key = step_key(controller, model, settings)
    step = _STEPS.get(key, lambda: _build_step(controller, model, settings))
    return ClosedLoop(controller, model, reference, settings, step)


def _build_step(controller: Controller, model: RobotModel, settings: SimSettings) -> ca.Function:
    n = controller.n
    plant = plant_step(model, settings.h, settings.integrator)
    sl = state_layout(n, controller.z_layout.size)
    s = ca.MX.sym("s", sl.size)
    ul = input_layout(n)
    u = ca.MX.sym("u", ul.size)
    p = ca.MX.sym("p", controller.p_layout.size)
    th = ca.MX.sym("theta", model.theta_layout.size)
    q, dq, a_prev, z = (s[sl.slice(k)] for k in ("q", "dq", "a_prev", "z"))
    x = ca.vertcat(q, dq)
    qd, dqd, ddqd = (u[ul.slice(k)] for k in ("qd", "dqd", "ddqd"))
    q_noisy = q + u[ul.slice("noise")]
    quantum = u[ul.slice("quantum")]
    safe = ca.if_else(quantum > 0, quantum, 1.0)
    q_meas = ca.if_else(quantum > 0, safe * ca.floor(q_noisy / safe + 0.5), q_noisy)
    measured = {"q": q_meas, "dq": dq, "a_prev": a_prev}
    y = ca.vertcat(*read_sensors(controller.y_layout, measured))
    tau, zn = controller.step(z, y, ca.vertcat(qd, dqd, ddqd), p)
    xn, a_end = plant(x, tau, th)
    traced = {"q": q, "dq": dq, "tau": tau, "qd": qd, "q_meas": q_meas, "z": z}
    step = ca.Function(
        "closed_loop_step",
        [s, u, p, th],
        [
            ca.vertcat(xn, a_end, zn),
            ca.vertcat(*(traced[k] for k in trace_layout(controller).names)),
        ],
        ["s", "u", "p", "theta"],
        ["s_next", "trace"],
    )
    if settings.integrator.name == "rk" and not splits(model, settings.integrator):
        # one SX Function, with common subexpressions merged (26 % fewer operations for
        # the paper's velocity-free loop; the same arithmetic, so the same results); a
        # split plant (many links) stays calls, so its C is one RK4 step, not four
        ex = step.expand()
        ins = [ca.SX.sym(ex.name_in(i), ex.sparsity_in(i)) for i in range(ex.n_in())]
        step = ca.Function(
            "closed_loop_step", ins, ex.call(ins), ex.name_in(), ex.name_out(), {"cse": True}
        )
    return step


def observed_step(loop: ClosedLoop) -> ca.Function:
    """The step of ``loop`` with the metrics and the divergence test (module docstring)."""
    st = loop.step
    n = loop.controller.n
    # an MX step (a split plant, many links) stays MX, so its calls stay calls
    sym = ca.SX.sym if st.is_a("SXFunction") else ca.MX.sym
    ins = [sym(st.name_in(i), st.sparsity_in(i)) for i in range(st.n_in())]
    acc = sym("acc", metric_layout(n).size)
    limit = sym("limit")
    s_next, trace = st.call(ins)
    tr = loop.trace
    # good: |q| and |dq| within the limit and the torque finite (NaN fails every test)
    good = ca.SX(1) if st.is_a("SXFunction") else ca.MX(1)
    for x in ca.vertsplit(ca.vertcat(trace[tr.slice("q")], trace[tr.slice("dq")])):
        good = ca.logic_and(good, ca.fabs(x) <= limit)
    for x in ca.vertsplit(trace[tr.slice("tau")]):
        good = ca.logic_and(good, ca.fabs(x) < ca.inf)
    acc_next = accumulate(acc, trace[tr.slice("qd")] - trace[tr.slice("q")], trace[tr.slice("tau")])
    return ca.Function(
        "observed_step",
        [*ins, acc, limit],
        [s_next, trace, acc_next, ca.logic_not(good)],
        [*st.name_in(), "acc", "limit"],
        ["s_next", "trace", "acc_next", "bad"],
        {"cse": True} if st.is_a("SXFunction") else {},
    )


class StepFailedError(RuntimeError):
    """A variable-step solver gave up over a sample: ``done`` samples before it ran."""

    def __init__(self, done: int, why: str) -> None:
        super().__init__(why)
        self.done, self.why = done, why


class CasadiLoop:
    """The C loop's interface (:meth:`~symtdc.simulation.compiled.NativeLoop.run`) in
    CasADi: the observed step's ``mapaccum`` over ``samples`` per call, with the state
    and the metrics accumulated, interpreted or JIT-compiled (``settings.jit``). It serves
    the runs that are not compiled, the variable-step integrators among them: when the
    solver fails within a call, the samples are stepped one at a time to find the one
    over which it failed (:class:`StepFailedError`)."""

    def __init__(self, loop: ClosedLoop, samples: int) -> None:
        self.step = observed_step(loop)
        self.samples, self.ny = samples, loop.trace.size
        H = self.step.mapaccum("chunk", samples, [0, 4], [0, 2])
        if loop.settings.jit:
            ins = [ca.MX.sym(H.name_in(i), H.sparsity_in(i)) for i in range(H.n_in())]
            H = ca.Function("chunk_jit", ins, H.call(ins), H.name_in(), H.name_out(), JIT_OPTIONS)
        self.chunk = H
        # a full call without a trace needs only the last state and metrics and the bad
        # flags: ``lean`` returns just those (numpy conversion of every column was a third
        # of a call); a call with a bad sample is made again in full, for its state there
        ins = [ca.MX.sym(H.name_in(i), H.sparsity_in(i)) for i in range(H.n_in())]
        S, _, A, B = H.call(ins)
        self.lean = ca.Function("chunk_lean", ins, [S[:, -1], A[:, -1], B])

    def run(
        self,
        s: np.ndarray,
        U: np.ndarray,
        p: np.ndarray,
        theta: np.ndarray,
        limit: np.ndarray,
        acc: np.ndarray,
        Y: np.ndarray | None = None,
        first: int = 0,
        every: int = 1,
    ) -> int:
        """As :meth:`NativeLoop.run <symtdc.simulation.compiled.NativeLoop.run>`: the
        samples of ``U`` (at most ``samples`` of them) from ``s``, which is updated in
        place with ``acc``; returns the number of good samples.

        Raises
        ------
        StepFailedError
            If the solver failed over a sample (``s``, ``acc`` and ``Y`` then hold the
            samples before it).
        """
        m = U.shape[1]
        if Y is None and m == self.samples:
            try:
                s_m, a_m, B = (np.asarray(a) for a in self.lean(s, U, p, theta, acc, limit))
                if not B.any():
                    s[:], acc[:] = s_m.ravel(), a_m.ravel()
                    return m
            except RuntimeError:
                pass  # the full call below finds the sample the solver failed over
        padded = np.hstack([U, np.repeat(U[:, -1:], self.samples - m, axis=1)])  # dropped
        try:
            S, T, A, B = (np.asarray(a) for a in self.chunk(s, padded, p, theta, acc, limit))
            failed = None
        except RuntimeError:
            S, T, A, B, failed = self._one_by_one(s, U, p, theta, acc, limit)
        ran = m if failed is None else failed[0]
        bad = np.flatnonzero(B[0, :ran]) if ran else np.zeros(0, dtype=int)
        done = int(bad[0]) if bad.size else ran
        if done:
            s[:], acc[:] = S[:, done - 1], A[:, done - 1]
        if Y is not None and done > first:
            kept = T[:, first:done:every]
            Y[:, : kept.shape[1]] = kept
        if failed is not None and not bad.size:
            raise StepFailedError(done, failed[1])
        return done

    def _one_by_one(
        self, s: np.ndarray, U: np.ndarray, p: Any, theta: Any, acc: np.ndarray, limit: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, str] | None]:
        """The samples one call each, up to the first over which the solver fails (its
        index and the solver's last line of message)."""
        cols: list[list[np.ndarray]] = [[np.zeros((n, 0))] for n in (s.size, self.ny, acc.size, 1)]
        s_k, a_k, failed = s, acc, None
        for j in range(U.shape[1]):
            try:
                out = [np.asarray(x) for x in self.step(s_k, U[:, j], p, theta, a_k, limit)]
            except RuntimeError as exc:
                lines = str(exc).strip().splitlines()
                failed = (j, lines[-1] if lines else "no message")
                break
            for c, x in zip(cols, out, strict=True):
                c.append(x.reshape(-1, 1))
            s_k, a_k = out[0].ravel(), out[2].ravel()
        S, T, A, B = (np.hstack(c) for c in cols)
        return S, T, A, B, failed  # no failure: the chunk failed, its samples did not
