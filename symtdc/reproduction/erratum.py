"""The misprint in the comparison controller's M̄: candidate readings and their evidence.

Section 5 prints M̄ = diag{1, 0.9} for the adaptive-gain sliding-mode TDC of ref. [9]. On
the paper's arm it fails Lemma 2 everywhere (‖I − M⁻¹M̄‖₂ ≥ 2.0) and the controller
diverges within ten samples, yet the paper's Figures 5–7 show it tracking. Each simple
misprint is a candidate reading; its evidence is

* the Lemma 2 margin on the printed model (:func:`symtdc.lemma2.check_lemma2`);
* whether it runs, and the distance of its e_max to the paper's Table 1 row;
* the shape the paper describes for Figures 5–7: joint 1's error the larger, and a
  torque fluctuation smaller than conventional TDC's.

The winning reading is the AGSM default (:meth:`AGSMGains.erratum`); docs/choices.md
records it as an erratum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symtdc.defaults import TIME
from symtdc.experiment import Experiment
from symtdc.lemma2 import Region, check_lemma2
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.reproduction.paper_values import TABLE1
from symtdc.reproduction.runs import Case, Outcome, run_study

#: label -> (M̄ diagonal, the misprint it assumes); the first row is the text as printed
CANDIDATES: dict[str, tuple[tuple[float, float], str]] = {
    "as printed": ((1.0, 0.9), "no misprint"),
    "decimal slip": ((0.1, 0.09), "both entries one decimal place too high"),
    "two decimal places": ((0.01, 0.009), "both entries two decimal places too high"),
    "slip in M̄1 only": ((0.1, 0.9), "one decimal place, first entry"),
    "slip in M̄2 only": ((1.0, 0.09), "one decimal place, second entry"),
    "swapped": ((0.9, 1.0), "entries swapped"),
    "swapped + slip": ((0.09, 0.1), "entries swapped and a decimal slip: two misprints"),
    "g m² for kg m²": ((1e-3, 9e-4), "another unit: grams instead of kilograms"),
}
#: the reading adopted as the AGSM default
ADOPTED = "decimal slip"


@dataclass(frozen=True)
class Evidence:
    """One candidate reading and what speaks for or against it."""

    label: str
    Mbar: tuple[float, float]
    misprint: str
    lemma2_worst: float
    lemma2_worst_lagrange: float
    status: str
    e_max: tuple[float, float]
    distance: float  # max over joints of |e_max / paper − 1|; inf when diverged
    joint1_larger: bool
    chatter: tuple[float, float]
    chatter_below_tdc: bool

    @property
    def runs(self) -> bool:
        return self.status == "ok"

    @property
    def shape_ok(self) -> bool:
        """Runs, with the error and torque shape the paper describes."""
        return self.runs and self.joint1_larger and self.chatter_below_tdc

    def row(self) -> list[object]:
        """A row of the evidence table."""
        e = "" if not self.runs else f"{self.e_max[0]:.4g}, {self.e_max[1]:.4g}"
        d = "—" if not np.isfinite(self.distance) else f"{100 * self.distance:.1f} %"
        return [
            self.label, f"diag{{{self.Mbar[0]:g}, {self.Mbar[1]:g}}}", self.misprint,
            f"{self.lemma2_worst:.3f}", f"{self.lemma2_worst_lagrange:.3f}", self.status, e, d,
            "yes" if self.shape_ok else "no",
        ]  # fmt: skip


HEADER = ["reading", "M̄", "misprint", "Lemma 2 worst (printed)", "Lemma 2 worst (lagrange)",
          "run", "e_max (rad)", "distance to Table 1", "shape of Figs. 5–7"]  # fmt: skip


def distance(e_max: tuple[float, float]) -> float:
    """Largest relative deviation of e_max from the paper's AGSM row of Table 1."""
    paper = np.array([TABLE1["agsm"][0][1], TABLE1["agsm"][1][1]])
    return float(np.max(np.abs(np.asarray(e_max) / paper - 1.0)))


def cases(time_s: float = TIME) -> list[Case]:
    """Every candidate on the AGSM preset, then conventional TDC (for its chatter)."""
    base = Experiment.from_fields(controller="agsm", time=time_s)
    out = [Case(f"agsm, M̄ {k}", base, what, {"Mbar": mb}) for k, (mb, what) in CANDIDATES.items()]
    return [
        *out,
        Case("tdc (chatter reference)", Experiment.from_fields(controller="tdc", time=time_s)),
    ]


def evidence(outcomes: list[Outcome] | None = None, time_s: float = TIME) -> list[Evidence]:
    """The evidence of every candidate from the outcomes of :func:`cases` (run when None)."""
    outs = outcomes if outcomes is not None else run_study(cases(time_s))
    tdc_chatter = np.asarray(outs[-1].metrics["tau_chatter"])
    printed, lagrange, params = build_model("printed"), build_model("lagrange"), ArmParams.paper()
    region = Region(time=1.0)  # q_d = sin 2πt repeats every second
    found = []
    for (label, (mb, what)), o in zip(CANDIDATES.items(), outs, strict=False):
        l2, l2l = (check_lemma2(m, params, mb, region=region, optimise=False).worst.norm
                   for m in (printed, lagrange))  # fmt: skip
        e = tuple(float(x) for x in o.e_max())
        ch = tuple(float(x) for x in o.metrics["tau_chatter"])
        found.append(Evidence(
            label=label,
            Mbar=mb,
            misprint=what,
            lemma2_worst=l2,
            lemma2_worst_lagrange=l2l,
            status=o.status,
            e_max=e,  # type: ignore[arg-type]
            distance=distance(e) if o.diverged_at is None else float("inf"),  # type: ignore[arg-type]
            joint1_larger=e[0] > e[1],
            chatter=ch,  # type: ignore[arg-type]
            chatter_below_tdc=bool(np.all(np.asarray(ch) < tdc_chatter)),
        ))  # fmt: skip
    return found


def scale_scan(factors: np.ndarray, time_s: float = TIME) -> list[tuple[float, str, float]]:
    """s, status and distance to Table 1 for M̄ = s · diag{1, 0.9}: where the fit is best."""
    base = Experiment.from_fields(controller="agsm", time=time_s)
    mb = np.array(CANDIDATES["as printed"][0])
    cases = [Case(f"s = {s:g}", base, changes={"Mbar": tuple(s * mb)}) for s in factors]
    out = []
    for s, o in zip(factors, run_study(cases), strict=True):
        d = distance(tuple(o.e_max())) if o.diverged_at is None else float("inf")  # type: ignore[arg-type]
        out.append((float(s), o.status, d))
    return out


__all__ = [
    "ADOPTED",
    "CANDIDATES",
    "HEADER",
    "Evidence",
    "cases",
    "distance",
    "evidence",
    "scale_scan",
]
