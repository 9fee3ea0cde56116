"""What every benchmark shares: medians of repeats, the machine, fitted exponents."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

Log = Callable[[str], None]


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    import casadi

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }


def fit_exponent(x: list[float], y: list[float]) -> float:
    """Slope of log y against log x (least squares)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def cpu_children(also_self: bool = False) -> float:
    """CPU time (s), user + system, of this process's finished child processes so far
    (compilers, the C reference, the command-line runs); with ``also_self``, plus this
    process's own, all its threads."""
    import resource

    who = [resource.RUSAGE_CHILDREN, *([resource.RUSAGE_SELF] if also_self else [])]
    return sum(r.ru_utime + r.ru_stime for r in map(resource.getrusage, who))


def wall_and_cpu(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Medians of the wall time and of the CPU time of this process (s) of ``fn``.

    On a shared machine the wall time also counts waiting for a core; the CPU time does
    not, so ratios of CPU times between this process and the C reference are the steadier.
    """
    walls, cpus = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def operations(fn: Any) -> int:
    """Operations ``fn`` evaluates per call: its instruction count, with each call of
    another Function (a split plant's RK4 step) counted as that Function's operations."""
    import casadi as ca

    if fn.is_a("SXFunction"):
        return int(fn.n_instructions())
    total = 0
    for k in range(fn.n_instructions()):
        if fn.instruction_id(k) == ca.OP_CALL:
            total += operations(fn.instruction_MX(k).which_function())
        else:
            total += 1
    return total
