"""What ``symtdc tune`` writes besides its history: the gains file and the convergence plot.

The gains file is written by :func:`write_gains` alone, so it can follow the toolkit's
gains-file format once that lands (``symtdc.gains_io``); until then it is a JSON object
with the controller, every gain by name, the free gains and the ``--set`` options that
reproduce the run.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from symtdc._atomic import write_atomic
from symtdc.controllers import Gains

FORMAT = "symtdc-tuned-gains/0"


def gains_sets(gains: Gains) -> list[str]:
    """``--set`` options (``NAME=V1,V2``) that give these gains on the command line."""
    out = []
    for k, v in gains.values().items():
        vals = v if isinstance(v, tuple) else (v,)
        out.append(f"{k}=" + ",".join(repr(float(x)) for x in vals))
    return out


def write_gains(path: Path, controller: str, gains: Gains, best: Any, spec: Any) -> Path:
    """The tuned gains as JSON (see the module docstring)."""
    data = {
        "format": FORMAT,
        "controller": controller,
        "gains": {k: list(v) if isinstance(v, tuple) else v for k, v in gains.values().items()},
        "feasible": best.feasible,
        "objective": best.objective if math.isfinite(best.objective) else None,
        "sets": gains_sets(gains),
        "experiment": spec.as_dict()["experiment"],
    }
    return write_atomic(path, json.dumps(data, indent=2) + "\n")


def write_observer(path: Path, gains: Gains) -> Path | None:
    """The observer's gains alone, in the file format of ``symtdc lmi design --json``, so
    that ``symtdc lmi check --observer-gains`` and ``--observer-gains`` read them."""
    obs = getattr(gains, "observer", None)
    if obs is None:
        return None
    return write_atomic(path, json.dumps({"gains": obs.as_dict()}, indent=2) + "\n")


def write_convergence(path: Path, history: Path, title: str) -> Path:
    """Best feasible objective per generation, and every feasible candidate."""
    gens: dict[int, float] = {}
    pts: list[tuple[int, float]] = []
    with open(history, newline="") as fh:
        for row in csv.DictReader(fh):
            g, ok, j = int(row["generation"]), row["feasible"] == "1", float(row["objective"])
            gens.setdefault(g, math.inf)
            if ok and math.isfinite(j):
                pts.append((g, j))
                gens[g] = min(gens[g], j)
    best, run = [], math.inf
    for g in sorted(gens):
        run = min(run, gens[g])
        best.append((g, run))
    fig, ax = plt.subplots(figsize=(6.5, 3.8), constrained_layout=True)
    if pts:
        ax.scatter(*zip(*pts, strict=True), s=6, alpha=0.35, label="feasible candidates")
    fin = [(g, b) for g, b in best if math.isfinite(b)]
    if fin:
        ax.plot(*zip(*fin, strict=True), "k-", lw=1.5, label="best so far")
        ax.set_yscale("log")
    ax.set_xlabel("generation")
    ax.set_ylabel("objective J")
    ax.set_title(f"symtdc tune: {title}")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
