"""What ``symtdc tune`` writes besides its history: the gains file and the convergence plot.

The gains file is the toolkit's (``"format": "symtdc-gains/2"``, :mod:`symtdc.gains_io`),
so ``symtdc simulate --gains``, ``sweep --gains``, ``lmi check --gains``, ``tde check
--gains`` and ``codegen --gains`` read it, with the tuned loop as their defaults: its
``scenario`` is the tuned experiment (:func:`symtdc.scenario.scenario_of`), its
``certificates`` the best candidate's closed-loop runs and, once ``symtdc tune`` has run
its final checks, Lemma 1 and Lemma 2 (:mod:`symtdc.certificates`). A tune with no
feasible candidate still writes its best gains, marked ``infeasible`` with the reason, and
the commands that read them refuse them unless ``--allow-uncertified``. The free-form
provenance records the tuning (feasibility, objective, the ``--set`` options that give
the same gains, and the experiment).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from symtdc._outputs import write_atomic
from symtdc.controllers import Gains
from symtdc.gains_io import write_gains as write_gains_file


def gains_sets(gains: Gains) -> list[str]:
    """``--set`` options (``NAME=V1,V2``) that give these gains on the command line."""
    out = []
    for k, v in gains.values().items():
        vals = v if isinstance(v, tuple) else (v,)
        out.append(f"{k}=" + ",".join(repr(float(x)) for x in vals))
    return out


def closed_loop(best: Any, spec: Any) -> dict[str, Any] | None:
    """The ``closed_loop`` certificate of the best candidate: its runs (the nominal one
    and the Monte Carlo scenarios) over the horizon, bounded or not, and the objective's
    ``e_max`` after the settling time (summed over joints, mean over the runs); None for
    a candidate that was never run (screened out by Lemma 1 or Lemma 2)."""
    terms = best.terms
    if not isinstance(terms, dict):
        return None
    e_max = terms.get("e_max")
    stable = best.violation.get("diverged", 0.0) <= 0
    horizon = float(spec.base.settings.time)
    return {
        "time": horizon,
        "stable": bool(stable),
        **({"stable_for": horizon} if stable else {}),
        "e_max": float(e_max) if e_max is not None and math.isfinite(e_max) else None,
        "settle": float(spec.objective.settle),
        "runs": len(spec.scenarios),
    }


def write_gains(
    path: Path,
    controller: str,
    gains: Gains,
    best: Any,
    spec: Any,
    certificates: dict[str, Any] | None = None,
) -> Path:
    """The tuned gains as a gains file (see the module docstring); ``certificates``
    (``lemma1``, ``lemma2`` of the final checks) join the closed-loop record."""
    from symtdc.scenario import scenario_of

    provenance = {
        "written_by": "symtdc tune",
        "feasible": best.feasible,
        "objective": best.objective if math.isfinite(best.objective) else None,
        "sets": gains_sets(gains),
        "experiment": spec.as_dict()["experiment"],
    }
    certs = dict(certificates or {})
    run = closed_loop(best, spec)
    if run is not None:  # the gate's run of the tuned loop, if given, with the search's e_max
        certs["closed_loop"] = {**run, **certs.get("closed_loop", {})} | {
            k: run[k] for k in ("e_max", "settle", "runs")
        }
    broken = [k for k, v in best.violation.items() if v > 0]
    why = best.note or ("violates " + ", ".join(broken) if broken else "")
    infeasible = None if best.feasible else f"no feasible candidate: {why or 'unknown'}"
    return write_gains_file(
        path,
        controller,
        gains,
        provenance,
        scenario=scenario_of(spec.base, spec.base.resolve()),
        certificates=certs,
        infeasible=infeasible,
    )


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
    order = sorted(gens)
    best = list(zip(order, itertools.accumulate((gens[g] for g in order), min), strict=True))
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
    if pts or fin:
        ax.legend(fontsize=8)
    else:  # nothing to label (matplotlib would warn about an empty legend)
        ax.text(0.5, 0.5, "no feasible candidate", transform=ax.transAxes, ha="center")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
