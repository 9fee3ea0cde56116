"""Start-up cost: ``symtdc simulate --compiled --time 10`` from process start to exit, with
a warm cache, against ``python -c "import casadi, numpy"``, measured in alternation.

Both run with Python's bytecode cache allowed (``PYTHONDONTWRITEBYTECODE`` removed from
their environment), as on a user's machine; a first, untimed run writes it.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from symtdc.benchmark.common import cpu_children


def _timed(cmd: list[str], env: dict[str, str], cwd: str) -> tuple[float, float]:
    c0, t0 = cpu_children(), time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - t0, cpu_children() - c0


def cli_startup(cache: str, repeats: int) -> dict[str, Any]:
    """Medians of wall and CPU time of the two commands of the module docstring."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["SYMTDC_CACHE_DIR"] = cache
    script = Path(sys.executable).with_name("symtdc")
    head = [str(script)] if script.exists() else [sys.executable, "-m", "symtdc.cli"]
    sim = [*head, "simulate", "--compiled", "--time", "10", "--quiet"]
    bare = [sys.executable, "-c", "import casadi, numpy"]
    cwd = str(Path(cache).parent)
    _timed(sim, env, cwd)  # compiles into the cache, writes the bytecode
    _timed(bare, env, cwd)
    rows: dict[str, list[tuple[float, float]]] = {"simulate": [], "import": []}
    for _ in range(repeats):
        rows["simulate"].append(_timed(sim, env, cwd))
        rows["import"].append(_timed(bare, env, cwd))
    out: dict[str, Any] = {"command": " ".join(["symtdc", *sim[len(head) :]])}
    for key, vals in rows.items():
        out[f"{key}_s"] = statistics.median(v[0] for v in vals)
        out[f"{key}_cpu_s"] = statistics.median(v[1] for v in vals)
    return out
