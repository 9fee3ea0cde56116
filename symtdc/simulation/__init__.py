"""Closed-loop simulation through CasADi integrators."""

from symtdc.simulation.loop import ClosedLoop, SimSettings, build_closed_loop, trace_layout
from symtdc.simulation.plant import INTEGRATORS, IntegratorOptions, plant_step
from symtdc.simulation.result import (
    METRIC_DOCS,
    MetricAccumulator,
    SimulationResult,
    compute_metrics,
)
from symtdc.simulation.run import CompiledLoop, simulate

__all__ = [
    "INTEGRATORS",
    "METRIC_DOCS",
    "ClosedLoop",
    "CompiledLoop",
    "IntegratorOptions",
    "MetricAccumulator",
    "SimSettings",
    "SimulationResult",
    "build_closed_loop",
    "compute_metrics",
    "plant_step",
    "simulate",
    "trace_layout",
]
