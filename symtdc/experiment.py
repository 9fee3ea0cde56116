"""One closed-loop experiment described by names and numbers, validated in one pass.

This is the Python call behind ``symtdc simulate``: everything the command line can say
is a field here, and :meth:`Experiment.resolve` checks all of it (names, dimensions,
signs, definiteness, finiteness) before any CasADi work starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from symtdc import _validate as v
from symtdc.controllers import (
    ADAPTIVE_CHOICES,
    CONTROLLER_NAMES,
    DEFAULT_ADAPTIVE,
    ESTIMATES,
    F_VARIANTS,
    MEASUREMENTS,
    OBSERVER_ONLY,
    VELOCITIES,
    Controller,
    Gains,
    ObserverOptions,
    build_controller,
    gains_class,
)
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.models import MODEL_NAMES, build_model
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation import (
    INTEGRATORS,
    IntegratorOptions,
    SimSettings,
    SimulationResult,
    simulate,
)

FrictionChoice = Literal["auto", "sign", "tanh"]
FRICTIONS: tuple[str, ...] = ("auto", "sign", "tanh")
ARM_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ArmParams))


def parse_set(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse one ``NAME=V1,V2,...`` override.

    Raises
    ------
    ParameterError
        If the text has no ``=``, an empty name, or a value that is not a number.
    """
    if "=" not in text:
        raise ParameterError(f"--set: expected NAME=VALUES such as KP=100,100, got {text!r}")
    name, _, rhs = text.partition("=")
    name = name.strip()
    if not name or not rhs.strip():
        raise ParameterError(f"--set: expected NAME=VALUES such as KP=100,100, got {text!r}")
    try:
        values = tuple(float(x) for x in rhs.split(","))
    except ValueError:
        raise ParameterError(
            f"--set {name}: values must be comma-separated numbers, got {rhs!r}"
        ) from None
    return name, values


def parse_sets(texts: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """Parse repeated ``--set`` arguments; a name given twice is an error."""
    out: dict[str, tuple[float, ...]] = {}
    for text in texts:
        name, values = parse_set(text)
        if name in out:
            raise ParameterError(f"--set {name}: given twice ({out[name]} and {values})")
        out[name] = values
    return out


def apply_sets(
    sets: Mapping[str, Sequence[float]],
    params: ArmParams,
    gains: Gains | None = None,
    owner: str = "",
) -> tuple[dict[str, tuple[float, ...]], ArmParams]:
    """Check ``--set`` overrides against the joint count and apply the arm's.

    Returns the gain overrides (for the caller's gains class) and the arm parameters
    with their overrides applied. Each override must have one value per joint (``g``:
    one value).
    """
    n = params.n
    gain_fields = gains.layout() if gains is not None else None
    gain_names = set(gain_fields.names) if gain_fields is not None else set()
    g_changes: dict[str, tuple[float, ...]] = {}
    a_changes: dict[str, Any] = {}
    for name, values in sets.items():
        vals = tuple(float(x) for x in values)
        if name not in gain_names and name not in ARM_FIELDS:
            gains_part = f"gains of {owner} are {sorted(gain_names)}, " if gains is not None else ""
            raise UnknownNameError(
                f"--set: unknown name {name!r}; {gains_part}arm parameters are {list(ARM_FIELDS)}"
            )
        want = 1 if name == "g" else n
        if gain_fields is not None and name in gain_names:
            want = gain_fields.field(name).size
        if len(vals) != want:
            what = "one value" if want == 1 else f"{want} values (one per joint)"
            raise ParameterError(f"--set {name}: expected {what}, got {len(vals)}")
        if name in gain_names:
            g_changes[name] = vals
        else:
            a_changes[name] = vals[0] if name == "g" else vals
    return g_changes, params.replace(**a_changes) if a_changes else params


@dataclass(frozen=True)
class Resolved:
    """An experiment with every name resolved to validated objects (no CasADi yet)."""

    gains: Gains
    params: ArmParams
    settings: SimSettings
    reference: Reference
    friction: Literal["sign", "tanh"]
    velocity: str
    observer: ObserverOptions | None
    adaptive: str | None


@dataclass(frozen=True)
class Experiment:
    """A closed-loop run named the way the command line names it.

    Parameters
    ----------
    controller
        Registered controller name (``"tdc"``).
    model
        ``"printed"`` or ``"lagrange"``.
    links
        Number of links (``printed`` is 2 only).
    measurement
        ``"ideal"`` or ``"difference"``.
    time, h, delay_steps
        Horizon (s), sample time (s), and d in L = d h.
    substeps, integrator
        Plant integration over one sample.
    friction, friction_velocity
        ``"auto"`` takes sign(dq) for ``rk`` and tanh(dq / v_s) for the variable-step
        solvers; v_s in rad/s.
    sets
        Overrides ``{name: values}`` of gains (by the paper's symbol) or arm parameters.
    reference
        q_d(t) as text, see :meth:`symtdc.reference.Reference.parse`.
    q0, dq0, noise_std, encoder_counts, seed, jit, compiled, log_every, divergence_limit
        See :class:`symtdc.simulation.SimSettings`.
    warm_start
        Fill the controller's measurement history from its first measurement
        (:mod:`symtdc.controllers.tde`).
    velocity
        ``"measured"`` or ``"observer"``; ``None`` takes the controller's own
        (``"observer"`` for velocity-free, else ``"measured"``).
    observer_f, observer_substeps, observer_estimate
        Observer options (:class:`symtdc.controllers.ObserverOptions`), used with the
        observer only.
    adaptive
        Adaptive law by name for ``agsm``, ``age`` and ``velocity-free``; ``None`` takes
        the controller's default.
    observer_gains
        A JSON file of observer gains (``symtdc lmi design --json``), applied before
        ``sets``; needs the observer.
    """

    controller: str = "tdc"
    model: str = "printed"
    links: int = 2
    measurement: str = "ideal"
    time: float = 10.0
    h: float = 1e-3
    delay_steps: int = 1
    substeps: int = 4
    integrator: str = "rk"
    friction: str = "auto"
    friction_velocity: float = 1e-3
    sets: Mapping[str, Sequence[float]] = dataclasses.field(default_factory=dict)
    reference: str = "sin(2*pi*t)"
    q0: Sequence[float] | None = None
    dq0: Sequence[float] | None = None
    noise_std: float = 0.0
    encoder_counts: int = 0
    seed: int = 0
    jit: bool = False
    compiled: bool = False
    log_every: int = 1
    divergence_limit: float = 1e3
    warm_start: bool = True
    velocity: str | None = None
    observer_f: str = "paper"
    observer_substeps: int = 1
    observer_estimate: str = "state"
    adaptive: str | None = None
    observer_gains: str | None = None

    def resolve(self) -> Resolved:
        """Validate every field and build gains, parameters, settings and reference."""
        for label, value, allowed in (
            ("controller", self.controller, CONTROLLER_NAMES),
            ("model", self.model, MODEL_NAMES),
            ("measurement", self.measurement, MEASUREMENTS),
            ("integrator", self.integrator, INTEGRATORS),
            ("friction", self.friction, FRICTIONS),
            ("velocity", self.velocity or "measured", VELOCITIES),
            ("observer F", self.observer_f, F_VARIANTS),
            ("observer estimate", self.observer_estimate, ESTIMATES),
        ):
            if value not in allowed:
                raise UnknownNameError(
                    f"{label}: unknown name {value!r}; expected one of {list(allowed)}"
                )
        n = v.positive_int("links", self.links)
        if self.model == "printed" and n != 2:
            raise ParameterError(f"links: model 'printed' is eq. (48), a 2-link arm; got links={n}")
        v.scalar("h (--step)", self.h, sign="positive")
        v.positive_int("delay_steps (--delay-steps)", self.delay_steps)
        velocity = self.velocity or ("observer" if self.controller in OBSERVER_ONLY else "measured")
        if self.controller in OBSERVER_ONLY and velocity != "observer":
            raise ParameterError(
                f"velocity: {self.controller!r} takes its velocity from the observer; "
                "use controller 'age' with velocity 'measured'"
            )
        laws = ADAPTIVE_CHOICES[self.controller]
        adaptive = self.adaptive
        if adaptive is not None and adaptive not in laws:
            what = f"one of {list(laws)}" if laws else "none (it has no adaptive law)"
            raise UnknownNameError(
                f"adaptive law: {adaptive!r} is not a law of {self.controller!r}; expected {what}"
            )
        if adaptive is None and laws:
            adaptive = DEFAULT_ADAPTIVE[self.controller]
        observer = ObserverOptions(
            self.observer_f,  # type: ignore[arg-type]
            v.positive_int("observer_substeps (--observer-substeps)", self.observer_substeps),
            self.observer_estimate,  # type: ignore[arg-type]
            self.model,
        )
        if velocity != "observer":
            if observer != ObserverOptions(model=self.model):
                raise ParameterError(
                    "observer options (--observer-f, --observer-substeps, --observer-estimate) "
                    f"apply with velocity 'observer' only; {self.controller!r} runs on measured "
                    "velocity (add --velocity observer)"
                )
            observer = None
        gcls = gains_class(self.controller, velocity)
        gains: Gains = gcls.default(n)
        if self.observer_gains is not None:
            if velocity != "observer":
                raise ParameterError(
                    "observer_gains (--observer-gains): needs the observer (velocity 'observer')"
                )
            from symtdc.gains_io import load_observer_gains

            og = load_observer_gains(self.observer_gains)
            if og.n != n:
                raise ParameterError(
                    f"--observer-gains: {self.observer_gains} has gains for {og.n} joints, "
                    f"the arm has {n}"
                )
            gains = gains.replace(**og.values())
        params = ArmParams.default(n)
        g_changes, params = apply_sets(self.sets, params, gains, owner=repr(self.controller))
        gains = gains.replace(**g_changes) if g_changes else gains
        if self.model == "printed" and (any(params.I) or params.lc != params.l):
            raise ParameterError(
                "model 'printed' (eq. (48)) has point masses only: lc must equal l and I be 0"
            )
        friction = self.friction
        if friction == "auto":
            friction = "sign" if self.integrator == "rk" else "tanh"
        if friction == "sign" and self.integrator != "rk":
            raise ParameterError(
                f"friction: {self.integrator!r} cannot step through sign(dq); "
                "use friction 'tanh' or 'auto'"
            )
        v.scalar("friction_velocity", self.friction_velocity, sign="positive")
        settings = SimSettings(
            time=self.time,
            h=self.h,
            integrator=IntegratorOptions(self.integrator, self.substeps),  # type: ignore[arg-type]
            q0=None if self.q0 is None else tuple(self.q0),
            dq0=None if self.dq0 is None else tuple(self.dq0),
            noise_std=self.noise_std,
            encoder_counts=self.encoder_counts,
            seed=self.seed,
            divergence_limit=self.divergence_limit,
            jit=self.jit,
            compiled=self.compiled,
            log_every=self.log_every,
        )
        for label, vec in (("q0", settings.q0), ("dq0", settings.dq0)):
            if vec is not None and len(vec) != n:
                raise ParameterError(
                    f"{label}: expected {n} values (one per joint), got {len(vec)}"
                )
        reference = Reference.parse(self.reference, n)
        return Resolved(
            gains,
            params,
            settings,
            reference,
            friction,
            velocity,
            observer,
            adaptive,  # type: ignore[arg-type]
        )

    def build(self, resolved: Resolved | None = None) -> tuple[Controller, RobotModel, Resolved]:
        """Build the controller and the model (the CasADi work)."""
        res = resolved or self.resolve()
        extra: dict[str, Any] = {"adaptive": res.adaptive} if res.adaptive else {}
        ctrl = build_controller(
            self.controller,
            n=res.params.n,
            h=self.h,
            gains=res.gains,
            measurement=self.measurement,
            delay_steps=self.delay_steps,
            warm_start=self.warm_start,
            velocity=res.velocity,
            observer=res.observer,
            **extra,
        )
        model = build_model(
            self.model,
            res.params.n,
            friction=res.friction,
            friction_velocity=self.friction_velocity,
        )
        return ctrl, model, res

    def run(
        self, progress: Callable[[str], None] | None = None, cache: str | None = None
    ) -> SimulationResult:
        """Resolve, build and simulate; raises DivergenceError with the partial result.

        ``cache`` is the directory of compiled code (``compiled=True``).
        """
        ctrl, model, res = self.build()
        return simulate(
            ctrl, model, res.params, res.settings, res.reference, progress=progress, cache=cache
        )
