"""One closed-loop experiment described by names and numbers, validated in one pass.

This is the Python call behind ``symtdc simulate``: everything the command line can say
is a field here, and :meth:`Experiment.resolve` checks all of it (names, dimensions,
signs, definiteness, finiteness) before any CasADi work starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, get_args

from symtdc import _validate as v
from symtdc._outputs import plain, record
from symtdc.controllers import (
    ADAPTIVE_LAWS,
    CONTROLLER_NAMES,
    CONTROLLERS,
    ESTIMATES,
    F_VARIANTS,
    MEASUREMENTS,
    VELOCITIES,
    Controller,
    Gains,
    ObserverGains,
    ObserverOptions,
    build_controller,
    controller_spec,
    gains_class,
)
from symtdc.controllers.observer import Estimate, FVariant
from symtdc.defaults import LINKS, REFERENCE
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.gains_io import GainsFile, open_gains
from symtdc.models import (
    MODEL_NAMES,
    ROBOT_PREFIX,
    check_spec,
    default_params,
    load_model,
    model_scenario,
)
from symtdc.models.base import Friction, RobotModel
from symtdc.models.urdf.robots import ROBOT_NAMES
from symtdc.options import apply_overrides, flag_of, option, options_of
from symtdc.params import ArmParams
from symtdc.reference import Reference, check_range
from symtdc.simulation import (
    SimSettings,
    SimulationResult,
    simulate,
)
from symtdc.simulation.plant import PlantOptions, require_mujoco

if TYPE_CHECKING:
    from symtdc.models.urdf.params import UrdfParams
    from symtdc.models.urdf.scenario import Scenario

FrictionChoice = Literal["auto", "sign", "tanh"]
FRICTIONS: tuple[str, ...] = get_args(FrictionChoice)
#: keywords of :class:`SimSettings` that :meth:`Experiment.from_fields` takes beside the
#: experiment's own (``time=2``)
SETTINGS_NAMES: frozenset[str] = frozenset(
    f.name for f in dataclasses.fields(SimSettings) if f.name != "integrator"
)
#: keywords of :class:`IntegratorOptions` it takes too, by their names there
INTEGRATOR_NAMES: dict[str, str] = {"integrator": "name", "substeps": "substeps"}


@dataclass(frozen=True)
class Resolved:
    """An experiment with every name resolved to validated objects (no CasADi yet)."""

    gains: Gains
    #: ArmParams, or the UrdfParams of a URDF model
    params: ArmParams | UrdfParams
    settings: SimSettings
    reference: Reference
    friction: Friction
    velocity: str
    observer: ObserverOptions | None
    adaptive: str | None
    #: the model's name (``printed``, ``lagrange``, ``urdf:PATH``, ``robot:NAME``)
    model_spec: str = "printed"
    #: a URDF model, loaded while resolving (it fixes n); None for the planar arms
    model: RobotModel | None = None
    #: a URDF model's default scenario (:mod:`symtdc.models.urdf.scenario`)
    scenario: Scenario | None = None
    #: the gains file the gains came from, if any
    gains_file: GainsFile | None = None


@dataclass(frozen=True)
class _Arm:
    """The model's name and joint count; a URDF model's model and scenario (resolve's)."""

    spec: str
    n: int
    model: RobotModel | None = None
    scenario: Scenario | None = None


@dataclass(frozen=True)
class Experiment:
    """A closed-loop run named the way the command line names it.

    Every field is declared once, with its default, its help and its command-line flag
    (:func:`symtdc.options.option`); ``symtdc simulate`` and ``symtdc sweep`` build their
    shared options from these fields and from those of :class:`SimSettings` and
    :class:`IntegratorOptions`.

    The run's settings are a :class:`SimSettings`, kept nested:
    ``Experiment(controller="tdc", settings=SimSettings(time=2.0))``, and
    ``exp.settings.time`` reads it. :meth:`from_fields` takes them flat, as the command
    line gives them: ``Experiment.from_fields(controller="tdc", time=2.0)``.

    Parameters
    ----------
    controller
        Registered controller name (``"tdc"``).
    velocity
        ``"measured"`` or ``"observer"``; ``None`` takes the controller's own
        (``"observer"`` for velocity-free, else ``"measured"``).
    observer_f, observer_substeps, observer_estimate
        Observer options (:class:`symtdc.controllers.ObserverOptions`), used with the
        observer only.
    gains
        A gains file (``"format": "symtdc-gains/2"`` or ``/1``, :mod:`symtdc.gains_io`)
        for this controller and joint count, applied before ``sets``. Its scenario is not
        applied here: :func:`symtdc.scenario.with_scenario` makes it the defaults. An older
        ``symtdc lmi design --json`` report gives the observer gains only.
    observer_gains
        Alias of ``gains`` (the older name).
    adaptive
        Adaptive law by name for ``agsm``, ``age`` and ``velocity-free``; ``None`` takes
        the controller's default.
    model
        ``"printed"``, ``"lagrange"`` or ``"urdf:PATH"`` (a URDF file; the ``robots``
        extra).
    robot
        A robot of example-robot-data by name (:data:`symtdc.models.urdf.robots.ROBOTS`);
        instead of ``model``. URDF models bring their scenario: reference, q0 and the
        gains M̄ (and K_P, K_D for tdc) unless given.
    links
        Number of links (``printed`` is 2 only; a URDF model has its own).
    measurement
        ``"ideal"`` or ``"difference"``.
    delay_steps
        d in L = d h.
    friction, friction_velocity
        ``"auto"`` takes sign(dq) for ``rk`` and tanh(dq / v_s) for the variable-step
        solvers; v_s in rad/s.
    sets
        Overrides ``{name: values}`` of gains (by the paper's symbol) or arm parameters.
    reference
        q_d(t) as text, see :meth:`symtdc.reference.Reference.parse`.
    warm_start
        Fill the controller's measurement history from its first measurement
        (:mod:`symtdc.controllers.base`).
    settings
        Horizon, sample time, integrator, initial state, sensor noise, compilation
        (:class:`symtdc.simulation.SimSettings`).
    plant
        The plant: symtdc's own, or MuJoCo with unmodeled dynamics
        (:class:`symtdc.simulation.plant.PlantOptions`; for :meth:`from_fields`
        a plant name is short for ``PlantOptions(name=...)``, a mapping for
        ``PlantOptions(**mapping)``).
    """

    controller: str = option(
        "tdc",
        choices=CONTROLLER_NAMES,
        help="; ".join(f"{name}: {row.summary}" for name, row in CONTROLLERS.items()),
    )
    velocity: str | None = option(
        None,
        choices=VELOCITIES,
        help="where dq and the delayed acceleration come from: 'measured' (see "
        "--measurement) or the 'observer' (18), which measures q only; default: the "
        "controller's first allowed source ("
        + "; ".join(f"{name}: {'/'.join(row.velocities)}" for name, row in CONTROLLERS.items())
        + ")",
    )
    observer_f: FVariant = option(
        "paper",
        choices=F_VARIANTS,
        help="F of the observer (18): 'paper' the delayed acceleration, 'tde' the TDE "
        "prediction with the current torque, 'model' the symbolic model at the estimates",
    )
    observer_substeps: int = option(1, type=int, help="explicit Euler observer steps per sample")
    observer_estimate: Estimate = option(
        "state",
        choices=ESTIMATES,
        help="velocity estimate: 'state' x2 + T x1, or 'derivative' dx1/dt as eq. (21) writes it",
    )
    gains: str | None = option(
        None,
        metavar="FILE",
        scenario=False,
        help="gains file (symtdc-gains/2 or /1, written by --save-gains of simulate or lmi "
        "design, or by tune) for this controller and joint count; the loop it records is "
        "the default of every option not given; --set applies after it",
    )
    observer_gains: str | None = option(
        None,
        metavar="FILE",
        scenario=False,
        help="alias of --gains; also reads the observer gains of an older "
        "'symtdc lmi design --json' report",
    )
    adaptive: str | None = option(
        None,
        choices=tuple(ADAPTIVE_LAWS),
        help="adaptive law: 'printed' eq. (14) with eps = dDelta/dt, 's-only' eq. (14) "
        "without its '- eps', 'plestan' the law of ref. [9]'s family; default: the "
        "controller's first ("
        + "; ".join(
            f"{name}: {'/'.join(row.adaptive_laws)}"
            for name, row in CONTROLLERS.items()
            if row.adaptive_laws
        )
        + ")",
    )
    model: str = option(
        "printed",
        metavar="MODEL",
        help="plant: 'printed' is eq. (48) as printed, 'lagrange' the Euler-Lagrange arm, "
        "'urdf:PATH' a URDF file (pip install 'symtdc[robots]'; docs/robots.md)",
    )
    robot: str | None = option(
        None,
        choices=ROBOT_NAMES,
        help="a robot of example-robot-data with its default scenario, instead of --model "
        "(pip install 'symtdc[robots]'; docs/robots.md)",
    )
    links: int = option(
        LINKS,
        type=int,
        help="number of links (lagrange); n != 2 uses Mbar = 0.05, KD = 80, KP = 200 per joint",
    )
    measurement: str = option(
        "ideal",
        choices=MEASUREMENTS,
        help="'ideal': true q, dq and consistent delayed acceleration; "
        "'difference': backward differences of sampled q",
    )
    delay_steps: int = option(1, type=int, help="d in L = d h")
    friction: FrictionChoice = option(
        "auto",
        choices=FRICTIONS,
        help="friction law; auto = sign for rk, tanh(dq/v_s) for cvodes/idas",
    )
    friction_velocity: float = option(1e-3, type=float, help="v_s of the tanh friction (rad/s)")
    sets: Mapping[str, Sequence[float]] = option(
        factory=dict,
        flag="--set",
        kind="sets",
        metavar="NAME=VALUES",
        help="override a gain by its symbol ("
        + "; ".join(
            f"{name}: {', '.join(f.name for f in dataclasses.fields(row.gains))}"
            for name, row in CONTROLLERS.items()
        )
        + f"; observer: {', '.join(f.name for f in dataclasses.fields(ObserverGains))}) "
        f"or an arm parameter ({', '.join(f.name for f in dataclasses.fields(ArmParams))}), "
        "e.g. --set KP=100,100; repeatable",
    )
    reference: str | None = option(
        None,
        help="q_d(t): one expression for all joints or one per joint separated by ';'; "
        f"default {REFERENCE} (planar arms) or the URDF model's scenario",
    )
    warm_start: bool = option(
        True,
        flag="--cold-start",
        kind="inverse",
        help="use the zeroed measurement history as it is on the first step, instead of "
        "filling it from the first measurement (docs/simulation.md)",
    )
    settings: SimSettings = dataclasses.field(default_factory=SimSettings)
    plant: PlantOptions = dataclasses.field(default_factory=PlantOptions)

    @classmethod
    def from_fields(cls, **flat: Any) -> Experiment:
        """An experiment from the flat keywords of the command line and :meth:`as_dict`:
        its fields, those of :class:`SimSettings` (changing ``settings``), ``integrator``
        (the method's name), ``substeps``, and ``plant`` as a name or a mapping too.
        ``Experiment.from_fields(time=2.0, substeps=8)`` is ``Experiment(settings=
        SimSettings(time=2.0, integrator=IntegratorOptions(substeps=8)))``; any other
        keyword is a TypeError."""
        settings: SimSettings = flat.pop("settings", None) or SimSettings()
        sim = {k: flat.pop(k) for k in list(flat) if k in SETTINGS_NAMES}
        integ = {INTEGRATOR_NAMES[k]: flat.pop(k) for k in list(flat) if k in INTEGRATOR_NAMES}
        unknown = sorted(set(flat) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise TypeError(f"Experiment() got unexpected keyword argument(s) {unknown}")
        if integ:
            sim["integrator"] = dataclasses.replace(settings.integrator, **integ)
        plant = flat.get("plant")
        if isinstance(plant, str):
            flat["plant"] = PlantOptions(name=plant)
        elif isinstance(plant, Mapping):
            flat["plant"] = PlantOptions(**plant)
        return cls(settings=dataclasses.replace(settings, **sim) if sim else settings, **flat)

    def replace(self, **changes: Any) -> Experiment:
        """This experiment with ``changes``, given as :meth:`from_fields` takes them."""
        own = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return Experiment.from_fields(**{**own, **changes})

    def as_dict(self) -> dict[str, Any]:
        """Every field as plain JSON data, the settings' fields beside the experiment's
        (``integrator`` is the method's name): the keywords of :meth:`from_fields`."""
        out, sim, opts = record(self), record(self.settings), self.settings.integrator
        del out["settings"], sim["integrator"]
        out["plant"] = self.plant.as_dict()
        return {**out, **sim, "integrator": opts.name, "substeps": opts.substeps}

    def resolve(self) -> Resolved:
        """Validate every field and build gains, parameters, settings and reference.

        Each step checks its fields once, in this order: the names, the model and its
        joint count, the costs of the run (:mod:`symtdc._validate`), the velocity source
        and the observer, the gains and arm parameters, the initial state and the
        reference; then what a MuJoCo plant needs.
        """
        self._check_names()
        spec = self._model_spec()
        friction = self._friction()
        arm = self._arm(spec, friction)
        self._check_costs(arm.n)
        velocity, adaptive, observer = self._sources(arm)
        gains, params, gains_file = self._gains_and_params(arm, velocity)
        settings = self._initial_state(arm)
        out = Resolved(
            gains=gains,
            params=params,
            settings=settings,
            reference=self._reference(arm, settings),
            friction=friction,
            velocity=velocity,
            observer=observer,
            adaptive=adaptive,
            model_spec=spec,
            model=arm.model,
            scenario=arm.scenario,
            gains_file=gains_file,
        )
        if self.plant.mujoco:
            from symtdc.simulation.mujoco_experiment import check_mujoco

            check_mujoco(self, out)
        return out

    def _check_names(self) -> None:
        """Every name field is one of its choices."""
        for f, opt in options_of(type(self)):
            allowed, value = opt.choice_list(), getattr(self, f.name)
            if allowed is not None and value is not None and value not in allowed:
                raise UnknownNameError(
                    f"{f.name.replace('_', ' ')} ({flag_of(f)}): unknown name {value!r}; "
                    f"expected one of {list(allowed)}"
                )

    def _model_spec(self) -> str:
        """The model's name, from ``robot`` or ``model`` (one of them)."""
        if self.robot is not None and self.model != "printed":
            raise ParameterError(
                f"robot ({self.robot!r}) and model ({self.model!r}): give one of them"
            )
        if self.plant.mujoco:  # the missing extra before anything is loaded
            require_mujoco()
        return check_spec(ROBOT_PREFIX + self.robot if self.robot else self.model)

    def _friction(self) -> Friction:
        """The friction law, ``auto`` resolved for the integrator, and v_s checked."""
        method = self.settings.integrator.name
        tanh = self.friction == "tanh" or (self.friction == "auto" and method != "rk")
        friction: Friction = "tanh" if tanh else "sign"
        if friction == "sign" and method != "rk":
            raise ParameterError(
                f"friction: {method!r} cannot step through sign(dq); use friction 'tanh' or 'auto'"
            )
        v.scalar("friction_velocity", self.friction_velocity, sign="positive")
        return friction

    def _arm(self, spec: str, friction: Friction) -> _Arm:
        """The joint count: ``links`` of a planar arm, that of a URDF model (loaded here,
        with its scenario)."""
        if spec in MODEL_NAMES:
            n = v.positive_int("links", self.links)
            v.check_build(n)  # the estimate is of the planar Lagrange arm
            if spec == "printed" and n != 2:
                raise ParameterError(
                    f"links: model 'printed' is eq. (48), a 2-link arm; got links={n}"
                )
            return _Arm(spec, n)
        model = load_model(spec, None, friction, self.friction_velocity)
        if self.observer_f == "model":
            raise ParameterError(
                "observer F 'model' (--observer-f model) is built on the planar arms; "
                f"use 'paper' or 'tde' with {spec!r}"
            )
        return _Arm(spec, model.n, model, model_scenario(spec, model))

    def _check_costs(self, n: int) -> None:
        """The delay line and the run's time within their limits (:mod:`symtdc._validate`)."""
        s = self.settings
        v.positive_int("delay_steps (--delay-steps)", self.delay_steps)
        v.check_delay(self.delay_steps, n, s.samples, s.h)
        m = s.integrator.substeps if s.integrator.name == "rk" else 4  # variable-step: as rk's
        v.check_run(s.samples, m, n, s.compiled)

    def _sources(self, arm: _Arm) -> tuple[str, str | None, ObserverOptions | None]:
        """The velocity source, the adaptive law, and the observer's options (None on
        measured velocity, where giving any of them is refused)."""
        velocity, adaptive = controller_spec(self.controller).choose(self.velocity, self.adaptive)
        observer = ObserverOptions(
            F=self.observer_f,
            substeps=v.positive_int(
                "observer_substeps (--observer-substeps)", self.observer_substeps
            ),
            estimate=self.observer_estimate,
            model=self.model if arm.spec in MODEL_NAMES else "printed",
        )
        if velocity == "observer":
            return velocity, adaptive, observer
        if observer != ObserverOptions(model=observer.model):
            raise ParameterError(
                "observer options (--observer-f, --observer-substeps, --observer-estimate) "
                f"apply with velocity 'observer' only; {self.controller!r} runs on measured "
                "velocity (add --velocity observer)"
            )
        return velocity, adaptive, None

    def _gains_and_params(
        self, arm: _Arm, velocity: str
    ) -> tuple[Gains, ArmParams | UrdfParams, GainsFile | None]:
        """The preset gains (with a URDF model's scenario), then the gains file's, then
        ``sets`` over gains and arm parameters."""
        gains: Gains = gains_class(self.controller, velocity).default(arm.n)
        if arm.scenario is not None:
            gains = gains.replace(**arm.scenario.gains_for(gains.layout().names))
        gains, gains_file = self._gains_from_file(gains, velocity, arm.n)
        base = ArmParams.default(arm.n) if arm.model is None else default_params(arm.model)
        applied = apply_overrides(self.sets, gains=gains, params=base, owner=repr(self.controller))
        params = applied.params
        if arm.spec == "printed" and (any(params.I) or params.lc != params.l):
            raise ParameterError(
                "model 'printed' (eq. (48)) has point masses only: lc must equal l and I be 0"
            )
        return applied.gains or gains, params, gains_file

    def _initial_state(self, arm: _Arm) -> SimSettings:
        """The settings, with a URDF model's q0 unless given; q0 and dq0 of n values."""
        settings = self.settings
        if arm.scenario is not None and settings.q0 is None:
            settings = dataclasses.replace(settings, q0=arm.scenario.q0)
        for label, vec in (("q0", settings.q0), ("dq0", settings.dq0)):
            if vec is not None and len(vec) != arm.n:
                raise ParameterError(
                    f"{label}: expected {arm.n} values (one per joint), got {len(vec)}"
                )
        return settings

    def _reference(self, arm: _Arm, settings: SimSettings) -> Reference:
        """q_d(t), within the divergence limit over the whole horizon."""
        text = self.reference
        if text is None:
            text = REFERENCE if arm.scenario is None else arm.scenario.reference
        reference = Reference.parse(text, arm.n)
        check_range(reference, settings.h, settings.samples, settings.divergence_limit)
        return reference

    def _gains_from_file(
        self, gains: Gains, velocity: str, n: int
    ) -> tuple[Gains, GainsFile | None]:
        """``gains`` with those of the gains file (``gains`` or its alias), if any."""
        if self.gains is not None and self.observer_gains is not None:
            raise ParameterError("--gains and --observer-gains are one option; give one")
        path = self.gains if self.gains is not None else self.observer_gains
        flag = "--gains" if self.gains is not None else "--observer-gains"
        if path is None:
            return gains, None
        got = open_gains(path, flag)
        if isinstance(got, GainsFile):
            return got.apply(gains, self.controller), got
        if velocity != "observer":  # an older lmi design report: observer gains only
            raise ParameterError(
                f"{flag}: {path} holds observer gains only, which needs the observer; "
                f"{self.controller!r} runs on measured velocity (add --velocity observer)"
            )
        if got.n != n:
            raise ParameterError(f"{flag}: {path} has gains for {got.n} joints, the arm has {n}")
        return gains.replace(**got.values()), None

    def build(self, resolved: Resolved | None = None) -> tuple[Controller, RobotModel, Resolved]:
        """Build the controller and the model (the CasADi work)."""
        res = resolved or self.resolve()
        ctrl = build_controller(
            self.controller,
            n=res.params.n,
            h=self.settings.h,
            gains=res.gains,
            measurement=self.measurement,
            delay_steps=self.delay_steps,
            warm_start=self.warm_start,
            velocity=res.velocity,
            observer=res.observer,
            model=res.model_spec,
            adaptive=res.adaptive,
        )
        model = res.model or load_model(
            res.model_spec,
            res.params.n,
            friction=res.friction,
            friction_velocity=self.friction_velocity,
        )
        return ctrl, model, res

    def check_kept(self) -> None:
        """Refuse a run whose kept samples would not fit in memory (:mod:`symtdc._validate`);
        cheap, before :meth:`resolve`. Sweeps keep no samples and skip it.

        A URDF model's joint count is known only once it is loaded: this check takes one
        joint for it (a lower bound), and :func:`symtdc.simulation.simulate` checks again
        with the exact count before it builds anything.
        """
        s = self.settings
        n = self.links if self.robot is None and self.model in MODEL_NAMES else 1
        v.check_kept(s.samples, s.log_every, n, s.h)

    def run(self, cache: str | None = None, resolved: Resolved | None = None) -> SimulationResult:
        """Resolve, build and simulate; raises DivergenceError with the partial result.

        ``cache`` is the directory of compiled code (``compiled=True``); ``resolved`` an
        earlier :meth:`resolve` of this experiment, to skip doing it again. A compiled
        run saves its start in its library's cache entry, and a run of the same
        experiment in another process starts from it without building
        (:class:`~symtdc.simulation.run.CompiledLoop`).
        """
        from symtdc.simulation.run import CompiledLoop, run_key

        self.check_kept()
        res = resolved or self.resolve()
        if self.plant.mujoco:
            from symtdc.simulation.mujoco_experiment import run_on_mujoco

            return run_on_mujoco(self, res, cache)
        material = self.plan_material(res)
        key = None if material is None else run_key(material)
        if key is not None and (loop := CompiledLoop.load(cache, key, res.settings)):
            return loop.run(res.reference)
        ctrl, model, res = self.build(res)
        return simulate(
            ctrl, model, res.params, res.settings, res.reference, cache=cache, record=key
        )

    def plan_material(self, resolved: Resolved) -> dict[str, Any] | None:
        """What a compiled run of this experiment depends on, by value: what names its
        run record (:func:`~symtdc.simulation.run.run_key`). None when its runs are not
        recorded: not compiled, or on a URDF model (built from a file while resolving)."""
        if not self.settings.compiled or resolved.model is not None or self.plant.mujoco:
            return None
        res = resolved
        return {
            "fields": self.as_dict(),
            "gains": plain(res.gains.values()),
            "params": plain(dataclasses.asdict(res.params)),
            "settings": plain(dataclasses.asdict(res.settings)),
            "reference": res.reference.text,
            "friction": res.friction,
            "velocity": res.velocity,
            "observer": None if res.observer is None else plain(dataclasses.asdict(res.observer)),
            "adaptive": res.adaptive,
            "model": res.model_spec,
        }
