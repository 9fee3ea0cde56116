"""The certificates a gains file records, and what they passed with.

A gains file of format 2 (:mod:`symtdc.gains_io`) keeps, under ``certificates``, what
its gains passed on the loop of its ``scenario`` (:mod:`symtdc.scenario`):

``lemma1``
    Lemma 1's conditions 1-4 and, when checked, the sampled-data condition 5, each with
    its verdict and margin (docs/lmi.md), C̄ and the sampling (h, substeps) they were
    decided at.
``lemma2``
    Lemma 2's TDE condition: the worst ‖I − M(q)⁻¹M̄‖₂ over the reference and the box,
    and its margin 1 − worst.
``closed_loop``
    The closed-loop run: its horizon, whether it stayed bounded (``stable``, and for how
    long: ``stable_for``), and its tracking error (``e_abs_max`` per joint; ``tune``
    records its objective's ``e_max`` after ``settle``).

The records are built from the reports of the checks (:func:`lemma1_record`,
:func:`lemma2_record`, :func:`closed_loop_record`) and read back by :func:`recorded`.
"""

from __future__ import annotations

from typing import Any

from symtdc._outputs import plain
from symtdc.gains_io import GainsFile

#: the certificate kinds, in the order they are written
KINDS: tuple[str, ...] = ("lemma1", "lemma2", "closed_loop")


def _finite(x: Any) -> float | None:
    return None if x is None else plain(float(x), finite=True)


def lemma1_record(report: Any) -> dict[str, Any]:
    """The ``lemma1`` record of a :class:`symtdc.lmi.Lemma1Report`."""
    sampled = getattr(report, "sampled", None)
    s = None if sampled is None else sampled.sampling
    conditions = [(c.name, c.holds, c.margin) for c in report.conditions]
    return {
        "holds": bool(report.holds),
        "lipschitz": float(report.lipschitz),
        **_lemma1(None if s is None else (s.h, s.substeps), conditions, report.summary()),
    }


def _lemma1(sampling: Any, conditions: Any, summary: str) -> dict[str, Any]:
    """``sampling`` (h, substeps) or None, ``conditions`` (name, holds, margin)."""
    h_m = None if sampling is None else {"h": float(sampling[0]), "substeps": int(sampling[1])}
    return {
        "sampling": h_m,
        "conditions": {n: {"holds": bool(ok), "margin": _finite(m)} for n, ok, m in conditions},
        "summary": summary,
    }


def lemma2_record(report: Any) -> dict[str, Any]:
    """The ``lemma2`` record of a :class:`symtdc.lemma2.Lemma2Report`."""
    return _lemma2(report.holds, report.worst.norm, report.margin, report.summary())


def _lemma2(holds: Any, worst_norm: Any, margin: Any, summary: str) -> dict[str, Any]:
    return {
        "holds": bool(holds),
        "worst_norm": float(worst_norm),
        "margin": float(margin),
        "summary": summary,
    }


def closed_loop_record(result: Any, horizon: float) -> dict[str, Any]:
    """The ``closed_loop`` record of a :class:`symtdc.simulation.SimulationResult` of a
    run over ``horizon`` seconds (diverged or not)."""
    return _closed_loop(horizon, result.diverged_at, result.metrics["e_abs_max"])


def _closed_loop(horizon: float, diverged: float | None, e_abs_max: Any) -> dict[str, Any]:
    return {
        "time": float(horizon),
        "stable": diverged is None,
        "stable_for": float(horizon if diverged is None else diverged),
        "diverged_at": None if diverged is None else float(diverged),
        "e_abs_max": [_finite(x) for x in e_abs_max],
    }


def from_gate(gate: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The certificates of a release gate's record (``GateReport.as_dict()`` of
    :mod:`symtdc.codegen.gate`, as ``symtdc tune`` keeps it in final_check.json)."""
    checks, scen = gate.get("checks", {}), gate.get("scenario", {})
    out: dict[str, dict[str, Any]] = {}
    if "Lemma 1" in checks and "conditions" in checks["Lemma 1"]:
        c = checks["Lemma 1"]
        h_m = scen.get("h"), scen.get("observer_substeps")
        conditions = [(d["name"], d["holds"], d["margin"]) for d in c["conditions"]]
        sampling = None if None in h_m else h_m
        out["lemma1"] = {"holds": bool(c["holds"]), **_lemma1(sampling, conditions, c["summary"])}
    if "Lemma 2" in checks:
        c = checks["Lemma 2"]
        out["lemma2"] = _lemma2(c["holds"], c["worst_norm"], c["margin"], c["summary"])
    if "closed loop" in checks:
        c = checks["closed loop"]
        out["closed_loop"] = _closed_loop(c["time"], c.get("diverged_at"), c["e_abs_max"])
    return out


def recorded(gf: GainsFile | None) -> dict[str, dict[str, Any]]:
    """The certificates of a gains file by kind (empty for a format-1 file)."""
    return {} if gf is None else {k: v for k, v in gf.certificates.items() if k in KINDS}


def passed(gf: GainsFile | None) -> bool:
    """True when the file records at least one certificate and every one passed
    (``holds``, or a ``stable`` run)."""
    recs = recorded(gf)
    return bool(recs) and all(r.get("holds", r.get("stable")) is True for r in recs.values())
