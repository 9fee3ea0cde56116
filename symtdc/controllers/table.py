"""The controller table: one row per controller, declared once.

A row names the builder, the gains class of the law, a one-line summary (the command
line's help), the velocity sources the law may run on, its adaptive laws and the
measurement of the loop that ships (what ``codegen`` exports and ``tune`` tunes on). Everything
else is derived from the rows: :data:`CONTROLLER_NAMES`, the command line's choices, the
gains class with or without the observer, the default gains, and the single check of a
velocity / adaptive-law choice (:meth:`ControllerSpec.choose`) that both
:class:`~symtdc.experiment.Experiment` and :func:`build_controller` use.

Adding a controller is one module with ``build(options, gains) -> Controller`` and a
gains dataclass, plus one row here (docs/controllers.md, "Adding a controller").
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from symtdc.controllers import age, agsm, pd_gravity, tdc
from symtdc.controllers.age import ADAPTIVE_LAWS
from symtdc.controllers.base import MEASUREMENTS, Controller, Gains
from symtdc.controllers.family import VELOCITIES, BuildOptions, observed
from symtdc.errors import ParameterError, UnknownNameError

#: build(options, gains) -> Controller, called with velocity, adaptive and gains resolved
Builder = Callable[[BuildOptions, Gains], Controller]


@dataclass(frozen=True)
class TuningSpace:
    """The search space ``symtdc tune`` takes without ``--free`` (docs/tuning.md).

    Parameters
    ----------
    free
        Free gains as ``NAME=LO:HI`` (:func:`symtdc.tuning.parse_free`).
    start
        Start member's values ``(name, value)`` where the preset gains would not do.
    """

    free: tuple[str, ...]
    start: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class ControllerSpec:
    """One row of the controller table.

    Parameters
    ----------
    name
        Name on the command line and in reports, e.g. ``"tdc"``.
    build
        ``build(options, gains) -> Controller``; it gets options whose ``velocity`` and
        ``adaptive`` are resolved (:meth:`choose`) and gains of :meth:`gains_class`.
    gains
        Gains dataclass of the law alone; with the observer, the observer's gains are
        appended (:func:`~symtdc.controllers.family.observed`).
    summary
        One line for ``--help`` and the docs.
    velocities
        Velocity sources the law may run on; the first is the default.
    adaptive_laws
        Names of the adaptive laws it accepts (:data:`~symtdc.controllers.age.ADAPTIVE_LAWS`); the
        first is the default; empty if it has none.
    measurement
        What the shipped loop reads (:data:`~symtdc.controllers.base.MEASUREMENTS`): the
        default of ``symtdc codegen`` (the exported C's sensors) and of ``symtdc tune``
        (the loop it tunes), so the loop tuned is the loop exported. ``"difference"``
        reads encoder positions only; ``"ideal"`` also reads the velocity and the delayed
        acceleration where the law needs them. With the default velocity source
        (:attr:`default_velocity`) it is the controller's export sensing.
    tuning
        The default search space of ``symtdc tune`` (and of ``symtdc paper --tuned``), or
        None: then ``--free`` is required. Bounds span the gains' useful decades on the
        paper's arm; M̄ up to 1 reaches past Lemma 2's limit, so the constraint, not the
        bound, decides.
    """

    name: str
    build: Builder
    gains: type[Gains]
    summary: str
    velocities: tuple[str, ...] = VELOCITIES
    adaptive_laws: tuple[str, ...] = ()
    measurement: str = "ideal"
    tuning: TuningSpace | None = None

    def __post_init__(self) -> None:
        bad = [x for x in self.velocities if x not in VELOCITIES] or not self.velocities
        if bad:
            raise ParameterError(f"{self.name}: velocities {self.velocities} not in {VELOCITIES}")
        unknown = [x for x in self.adaptive_laws if x not in ADAPTIVE_LAWS]
        if unknown:
            raise ParameterError(f"{self.name}: unknown adaptive laws {unknown}")
        if self.measurement not in MEASUREMENTS:
            raise ParameterError(
                f"{self.name}: measurement {self.measurement!r} not in {MEASUREMENTS}"
            )

    @property
    def default_velocity(self) -> str:
        """The velocity source used when none is given."""
        return self.velocities[0]

    @property
    def default_adaptive(self) -> str | None:
        """The adaptive law used when none is given (``None`` if it has none)."""
        return self.adaptive_laws[0] if self.adaptive_laws else None

    def choose(self, velocity: str | None, adaptive: str | None) -> tuple[str, str | None]:
        """Validate a velocity source and an adaptive law for this row; fill defaults.

        Raises
        ------
        UnknownNameError
            For a velocity that is no source at all, or an adaptive law this controller
            does not have.
        ParameterError
            For a source this controller cannot run on (velocity-free on ``measured``).
        """
        velocity = self.default_velocity if velocity is None else velocity
        if velocity not in VELOCITIES:
            raise UnknownNameError(
                f"velocity: unknown {velocity!r}; expected one of {list(VELOCITIES)}"
            )
        if velocity not in self.velocities:
            allowed = " or ".join(repr(x) for x in self.velocities)
            others = [r.name for r in CONTROLLERS.values() if velocity in r.velocities]
            raise ParameterError(
                f"velocity: {self.name!r} runs with velocity {allowed} only, got {velocity!r}"
                f"; controllers that take {velocity!r}: {others}"
            )
        laws = self.adaptive_laws
        if adaptive is not None and adaptive not in laws:
            what = f"one of {list(laws)}" if laws else "none (it has no adaptive law)"
            raise UnknownNameError(
                f"adaptive law: {adaptive!r} is not a law of {self.name!r}; expected {what}"
            )
        return velocity, (self.default_adaptive if adaptive is None else adaptive)

    def gains_class(self, velocity: str | None = None) -> type[Gains]:
        """Gains dataclass with the given velocity source (the observer's gains added)."""
        velocity, _ = self.choose(velocity, None)
        return self.gains if velocity == "measured" else observed(self.gains)

    def default_gains(self, n: int, velocity: str | None = None) -> Gains:
        """The preset gains for n joints and the given velocity source."""
        return self.gains_class(velocity).default(n)

    def make(self, options: BuildOptions, gains: Gains | None = None) -> Controller:
        """Build the controller: resolve the options against the row, then ``build``."""
        velocity, adaptive = self.choose(options.velocity, options.adaptive)
        options = dataclasses.replace(options, velocity=velocity, adaptive=adaptive)
        gains = gains if gains is not None else self.default_gains(options.n, velocity)
        return self.build(options, gains)


_ROWS = (
    ControllerSpec(
        "tdc", tdc.build, tdc.TDCGains,
        "conventional time delay control, eq. (6)",
        tuning=TuningSpace(("Mbar=0.005:1", "KP=1:2000", "KD=1:500")),
    ),
    ControllerSpec(
        "agsm", agsm.build, agsm.AGSMGains,
        "adaptive-gain sliding-mode TDC of ref. [9]",
        adaptive_laws=agsm.AGSM_LAWS,
        tuning=TuningSpace(("Mbar=0.005:1", "KS=0.5:100", "beta=1:500", "alpha=0.1:1000")),
    ),
    ControllerSpec(
        "ge", age.build_ge, age.GEGains,
        "TDC with a fixed gradient estimator, eq. (13)",
    ),
    ControllerSpec(
        "age", age.build_age, age.AGEGains,
        "TDC with the adaptive gradient estimator, eqs. (14)-(15)",
        adaptive_laws=tuple(ADAPTIVE_LAWS),
    ),
    ControllerSpec(
        "velocity-free", functools.partial(age.build_age, name="velocity-free"), age.AGEGains,
        "the paper's velocity-free adaptive TDC, eq. (21): age on the observer (18)",
        velocities=("observer",), adaptive_laws=tuple(ADAPTIVE_LAWS),
        measurement="difference",  # encoders only: the paper's velocity-free point
        # the start member's observer is certified (symtdc lmi design --T 10,10 --eta-min
        # 0.01, docs/lmi.md): the paper's fails Lemma 1, and a feasible start member lets
        # the search begin inside the feasible set
        tuning=TuningSpace(
            ("Mbar=0.005:1", "KS=0.5:100", "beta=1:500", "T=1:100", "L1=1:1000",
             "L2=1:10000", "k1=0.01:100"),
            (("T", 10.0), ("L1", 10.32), ("L2", 26.66), ("k1", 0.27)),
        ),
    ),
    ControllerSpec(
        "pd-gravity", pd_gravity.build, pd_gravity.PDGravityGains,
        "baseline: PD plus gravity compensation G(q) of the nominal model",
        velocities=("measured",),
    ),
)  # fmt: skip
#: the controller table, by name
CONTROLLERS: dict[str, ControllerSpec] = {row.name: row for row in _ROWS}
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)
#: the controllers with a search space (:attr:`ControllerSpec.tuning`): ``tune``'s
#: default, and the comparison of ``paper --tuned``
TUNABLE: tuple[str, ...] = tuple(name for name, row in CONTROLLERS.items() if row.tuning)


def controller_spec(name: str) -> ControllerSpec:
    """The row of controller ``name``.

    Raises
    ------
    UnknownNameError
        If no row has that name.
    """
    if name not in CONTROLLERS:
        raise UnknownNameError(
            f"controller: unknown name {name!r}; expected one of {list(CONTROLLER_NAMES)}"
        )
    return CONTROLLERS[name]


def gains_class(name: str, velocity: str | None = None) -> type[Gains]:
    """Gains dataclass of controller ``name`` with the given velocity source.

    ``velocity`` defaults to the row's own (``"observer"`` for velocity-free). With
    ``"observer"`` the class also holds the observer's gains.
    """
    return controller_spec(name).gains_class(velocity)


def default_gains(name: str, n: int, velocity: str | None = None) -> Gains:
    """The preset gains of ``name`` for n joints and the given velocity source."""
    return controller_spec(name).default_gains(n, velocity)


def build_controller(
    name: str,
    options: BuildOptions | None = None,
    gains: Gains | None = None,
    **changes: Any,
) -> Controller:
    """Build controller ``name`` from its row.

    Parameters
    ----------
    name
        A key of :data:`CONTROLLERS`.
    options
        Structural choices; :class:`BuildOptions` defaults when ``None``.
    gains
        Gains of :func:`gains_class`; the row's preset when ``None``.
    **changes
        Fields of :class:`BuildOptions` to set (``n=3``, ``velocity="observer"``, ...).
    """
    spec = controller_spec(name)
    fields = {f.name for f in dataclasses.fields(BuildOptions)}
    unknown = sorted(set(changes) - fields)
    if unknown:
        raise UnknownNameError(
            f"{name}: unknown build option(s) {unknown}; expected some of {sorted(fields)}"
        )
    base = options if options is not None else BuildOptions()
    return spec.make(dataclasses.replace(base, **changes) if changes else base, gains)


__all__ = [
    "CONTROLLERS",
    "CONTROLLER_NAMES",
    "TUNABLE",
    "BuildOptions",
    "Builder",
    "ControllerSpec",
    "TuningSpace",
    "build_controller",
    "controller_spec",
    "default_gains",
    "gains_class",
]
