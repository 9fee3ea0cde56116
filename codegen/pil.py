"""Processor in the loop: the whole closed loop (reference, controller, plant RK4) on
the emulated Cortex-M4F in float, against the host double simulation.

The plant over one sample is ``symtdc.simulation.plant_step`` with the arm parameters
fixed, and the reference is ``Reference.fn``; both are generated as kernels like the
controller, in the same real type and math. ``c/pil_main.c`` runs the loop exactly as
``symtdc.simulation`` does (sample k: reference at t = k h, e = qd - q, measure, step,
plant over [t_k, t_k + h)) and prints e_abs_max, tau_abs_max and the sum of e^2 per
joint. The same program also runs on the host (float and double builds), which
separates what float rounding does from what the MCU does: the host float build must
print the same bytes as the MCU.

The program fills y from the sensor table (:data:`symtdc.layout.SENSORS`, which says
which field of the closed-loop state each sensor reads); it keeps the plant part of that
state in two C arrays, :data:`C_ARRAYS`: ``x`` holds the plant state x = (q, dq) and ``a``
the acceleration reading a_prev.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.codegen.capi import PACKAGE, c_number, literals
from symtdc.codegen.errors import CodegenError, TargetRunError
from symtdc.codegen.export import Export
from symtdc.codegen.kernel import KernelSource, generate_kernel, kernel_function
from symtdc.codegen.replay import decode
from symtdc.codegen.toolchain import build_programs, run_firmware, run_host
from symtdc.controllers.base import Controller
from symtdc.errors import DivergenceError
from symtdc.layout import SENSORS, plant_layout, state_layout
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation import IntegratorOptions, SimSettings, build_closed_loop, plant_step
from symtdc.simulation import simulate as host_simulate
from symtdc.toolchain import render

#: relative and absolute parts of the PIL tolerance on e_abs_max (docs/codegen.md)
PIL_RTOL = 1e-3
PIL_ATOL = 1e-5
#: C array of the PIL program -> the closed-loop state fields it holds, in order
C_ARRAYS: dict[str, tuple[str, ...]] = {"x": plant_layout(1).names, "a": ("a_prev",)}


@dataclass(frozen=True)
class PilSettings:
    """The closed loop to run.

    Parameters
    ----------
    time
        Horizon (s); a whole number of samples.
    substeps
        RK4 steps per sample of the plant.
    model_params
        Model parameters (ArmParams, or a URDF model's UrdfParams); the paper's arm for
        n = 2 by default.
    reference
        Desired trajectory; q_d = sin(2 pi t) on every joint by default.
    """

    time: float = 10.0
    substeps: int = 4
    model_params: Any = None
    reference: Reference | None = None

    def loop(self, n: int, h: float) -> tuple[Any, Reference, SimSettings]:
        """The model parameters, the reference and the host simulation's settings of the
        loop of a controller of ``n`` joints at sample time ``h``."""
        sim = SimSettings(time=self.time, h=h, integrator=IntegratorOptions("rk", self.substeps))
        return self.model_params or ArmParams.default(n), self.reference or Reference.sine(n), sim


@dataclass(frozen=True)
class PilRun:
    """Metrics a PIL program printed."""

    samples: int
    status: int
    e_abs_max: np.ndarray
    tau_abs_max: np.ndarray
    raw: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class SimulationMetrics:
    """What the host double simulation (``symtdc.simulation.simulate``) gave.

    Attributes
    ----------
    e_abs_max, tau_abs_max
        Per joint, over the samples kept.
    samples
        Samples kept: N, or the first bad sample when the loop diverged.
    diverged
        True if the run diverged.
    """

    e_abs_max: np.ndarray
    tau_abs_max: np.ndarray
    samples: int
    diverged: bool


@dataclass(frozen=True)
class PilResult:
    """PIL on the MCU, the same program on the host, and the host double simulation.

    Attributes
    ----------
    mcu
        The closed loop on the emulated Cortex-M4F.
    host_same
        The same program and real type built for the host.
    host_double
        The same program in double on the host, when asked for.
    simulation
        The host double simulation through CasADi.
    tolerance
        Allowed |e_abs_max(MCU) - e_abs_max(simulation)| per joint.
    same_bytes_required
        The MCU must print the host build's bytes (float with portable math).
    h
        Sample time (s) of the loop, for the times of :attr:`diverged_at`.
    """

    mcu: PilRun
    host_same: PilRun
    host_double: PilRun | None
    simulation: SimulationMetrics
    tolerance: np.ndarray
    same_bytes_required: bool = True
    h: float = 1e-3

    @property
    def deviation(self) -> np.ndarray:
        """|e_abs_max(MCU) - e_abs_max(host double simulation)| per joint."""
        return np.abs(self.mcu.e_abs_max - self.simulation.e_abs_max)

    @property
    def mcu_matches_host(self) -> bool:
        """The MCU printed the same bytes as the host build of the same program."""
        return self.mcu.raw == self.host_same.raw

    @property
    def diverged_at(self) -> dict[str, float | None]:
        """Time (s) of the first sample beyond the divergence limit (or non-finite), on
        the MCU (``"mcu"``) and in the host simulation (``"simulation"``); None on a side
        that stayed bounded over the horizon."""
        mcu = self.mcu.samples * self.h if self.mcu.status != 0 else None
        sim = self.simulation.samples * self.h if self.simulation.diverged else None
        return {"mcu": mcu, "simulation": sim}

    @property
    def within_tolerance(self) -> bool:
        """Both loops stayed bounded over the whole horizon and the MCU's e_abs_max is
        within :func:`pil_tolerance` of the host simulation's on every joint."""
        return (
            self.mcu.status == 0
            and not self.simulation.diverged
            and self.mcu.samples == self.simulation.samples
            and bool(np.all(self.deviation <= self.tolerance))
        )

    @property
    def failure(self) -> str | None:
        """Why the run failed, in one line, or ``None`` when it passed.

        A loop that diverged fails, on whichever side it did (an MCU that reproduces a
        diverging host simulation is a faithful build of a loop that must not ship).
        Same bytes as the host build are required where they are promised: float with
        portable math. A double (or ``libm``) build calls each platform's sin and cos in
        the plant and reference kernels, which glibc and newlib need not round alike.
        """
        div = self.diverged_at
        if any(t is not None for t in div.values()):
            labels = {"mcu": "the MCU loop", "simulation": "the host simulation"}
            return "PIL: " + ", ".join(
                labels[k] + (" stayed bounded" if t is None else f" diverged at t = {t:.6g} s")
                for k, t in div.items()
            )
        if self.mcu.samples != self.simulation.samples:
            return (
                f"PIL: {self.mcu.samples} samples on the MCU, {self.simulation.samples} in "
                "the host simulation"
            )
        if not self.within_tolerance:
            worst = int(np.argmax(self.deviation - self.tolerance))
            return (
                f"PIL: joint {worst + 1} e_abs_max {self.mcu.e_abs_max[worst]:.9g} on the MCU vs "
                f"{self.simulation.e_abs_max[worst]:.9g} in the host simulation, deviation "
                f"{self.deviation[worst]:.3e} > tolerance {self.tolerance[worst]:.3e}"
            )
        if self.same_bytes_required and not self.mcu_matches_host:
            return "PIL: the MCU printed other bytes than the host build of the same program"
        return None

    @property
    def passed(self) -> bool:
        """Both loops bounded, within tolerance, and the same bytes where promised
        (:attr:`failure` is None)."""
        return self.failure is None

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view."""
        e_abs_max = {
            "mcu": self.mcu.e_abs_max.tolist(),
            "simulation": self.simulation.e_abs_max.tolist(),
            "deviation": self.deviation.tolist(),
            "tolerance": self.tolerance.tolist(),
        }
        if self.host_double is not None:
            e_abs_max["host_double_c"] = self.host_double.e_abs_max.tolist()
        return {
            "passed": self.passed,
            "failure": self.failure,
            "within_tolerance": self.within_tolerance,
            "mcu_matches_host_build": self.mcu_matches_host,
            "same_bytes_required": self.same_bytes_required,
            "samples": {"mcu": self.mcu.samples, "simulation": self.simulation.samples},
            "diverged": {"mcu": self.mcu.status != 0, "simulation": self.simulation.diverged},
            "diverged_at": self.diverged_at,
            "e_abs_max": e_abs_max,
            "tau_abs_max": {
                "mcu": self.mcu.tau_abs_max.tolist(),
                "simulation": self.simulation.tau_abs_max.tolist(),
            },
        }


def pil_tolerance(e_abs_max: np.ndarray) -> np.ndarray:
    """Tolerance on e_abs_max per joint: PIL_RTOL |e| + PIL_ATOL (docs/codegen.md)."""
    return PIL_RTOL * np.abs(e_abs_max) + PIL_ATOL


def plant_and_reference(
    export: Export, model: RobotModel, params: ArmParams, reference: Reference, substeps: int
) -> tuple[KernelSource, KernelSource]:
    """Generate the plant and reference kernels in the export's real type and math."""
    c = export.controller
    plant = plant_step(model, c.h, IntegratorOptions("rk", substeps), inline=True)
    pk = kernel_function(plant, "pil_plant", {"theta": params.pack()})
    rk = kernel_function(reference.fn, "pil_reference")
    real, math = export.options.real, export.options.math
    kernels = generate_kernel(pk, real, math), generate_kernel(rk, real, math)
    for k in kernels:
        if k.sizes.iw or k.sizes.w:
            raise CodegenError(f"{k.name} needs work arrays; the PIL program passes none")
    return kernels


def sensor_plan(controller: Controller) -> list[tuple[int, str, int]]:
    """For each entry of y: (index in y, C array ``x`` or ``a``, index in that array).

    Raises
    ------
    CodegenError
        For a sensor whose state field no C array holds.
    """
    n = controller.n
    plan = []
    for f in controller.y_layout.fields:
        state = SENSORS[f.name].state if f.name in SENSORS else None
        where = [(arr, fields.index(state)) for arr, fields in C_ARRAYS.items() if state in fields]
        if not where:
            known = sorted(
                s.name for s in SENSORS.values() if any(s.state in v for v in C_ARRAYS.values())
            )
            raise CodegenError(
                f"{controller.name}: sensor {f.name!r} has no source in codegen.pil.C_ARRAYS "
                f"(known: {known})"
            )
        arr, block = where[0]
        start = controller.y_layout.slice(f.name).start
        plan += [(start + i, arr, block * n + i) for i in range(f.size)]
    return plan


def pil_config(
    export: Export,
    kernels: tuple[KernelSource, KernelSource],
    s0: np.ndarray,
    samples: int,
    limit: float,
) -> str:
    """Text of ``pil_config.h``."""
    c, real = export.controller, export.options.real
    st = state_layout(c.n, c.z_layout.size).unpack(s0)
    x0, a0 = (np.concatenate([st[f] for f in C_ARRAYS[arr]]) for arr in ("x", "a"))
    return render(
        PACKAGE,
        "pil_config.h.j2",
        P=export.prefix,
        kernels=kernels,
        n=c.n,
        samples=samples,
        h=c_number(c.h, real),
        limit=c_number(limit, real),
        arg=max(k.sizes.arg for k in kernels),
        res=max(*(k.sizes.res for k in kernels), 3),
        fill=sensor_plan(c),
        tables=[(name, literals(v, real)) for name, v in (("p", c.p), ("x0", x0), ("a0", a0))],
    )


def parse_pil(text: str, real: str) -> PilRun:
    """Parse the output of ``pil_main.c``."""
    raw = {}
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] in ("K", "E", "T", "Q", "X"):
            raw[parts[0]] = " ".join(parts[1:])
    if "K" not in raw or "E" not in raw:
        raise TargetRunError(f"PIL output has no metrics:\n{text[-1000:]}")
    done, status = (int(v) for v in raw["K"].split())
    return PilRun(
        done,
        status,
        decode(raw["E"], real).astype(float),
        decode(raw["T"], real).astype(float),
        raw,
    )


def build_pil(
    export: Export,
    model: RobotModel,
    build_dir: Path,
    settings: PilSettings | None = None,
    mcu: bool = True,
) -> tuple[Path, Path | None]:
    """Generate and build the PIL program for ``export``: (host exe, MCU elf or None)."""
    settings = settings or PilSettings()
    c = export.controller
    params, reference, sim = settings.loop(c.n, c.h)
    loop = build_closed_loop(c, model, reference, sim)
    s0 = loop.initial_state(params)
    kernels = plant_and_reference(export, model, params, reference, settings.substeps)
    build_dir.mkdir(parents=True, exist_ok=True)
    for k in kernels:
        (build_dir / f"{k.name}.h").write_text(k.header)
        (build_dir / f"{k.name}.c").write_text(k.source)
    (build_dir / "pil_config.h").write_text(
        pil_config(export, kernels, s0, sim.samples, sim.divergence_limit)
    )
    return build_programs(
        export, build_dir, "pil", [build_dir / f"{k.name}.c" for k in kernels], mcu=mcu
    )


def simulation_metrics(
    export: Export,
    model: RobotModel,
    settings: PilSettings | None = None,
) -> SimulationMetrics:
    """The host double simulation of the same closed loop (CasADi)."""
    c = export.controller
    params, reference, sim = (settings or PilSettings()).loop(c.n, c.h)
    try:
        result = host_simulate(c, model, params, sim, reference)
        diverged = False
    except DivergenceError as exc:
        result, diverged = exc.result, True
    kept = sim.samples if result.diverged_at is None else round(result.diverged_at / c.h)
    return SimulationMetrics(
        np.asarray(result.metrics["e_abs_max"], dtype=float),
        np.asarray(result.metrics["tau_abs_max"], dtype=float),
        int(kept),
        diverged,
    )


def run_pil(
    export: Export,
    model: RobotModel,
    build_dir: Path,
    settings: PilSettings | None = None,
    double_export: Export | None = None,
) -> PilResult:
    """Run the PIL comparison (module docstring).

    Parameters
    ----------
    export
        The controller export to run on the MCU (float for the paper's claim).
    model
        Plant model.
    build_dir
        Where the programs are built.
    settings
        Horizon, plant integration, arm parameters.
    double_export
        A double export of the same controller, for a host double run of the same
        program (optional).
    """
    settings = settings or PilSettings()
    real = export.options.real
    exe, elf = build_pil(export, model, build_dir / real, settings)
    assert elf is not None  # build_pil builds it when mcu=True
    mcu = parse_pil(run_firmware(elf), real)
    host_same = parse_pil(run_host(exe), real)
    host_double = None
    if double_export is not None:
        dexe, _ = build_pil(double_export, model, build_dir / "double-host", settings, mcu=False)
        host_double = parse_pil(run_host(dexe), "double")
    sim = simulation_metrics(export, model, settings)
    return PilResult(
        mcu,
        host_same,
        host_double,
        sim,
        pil_tolerance(sim.e_abs_max),
        same_bytes_required=export.options.portable_math,
        h=export.controller.h,
    )
