"""``symtdc paper``: Table 1, Figures 2–13, the ablation, Remark 4 and a noise study.

:func:`reproduce` runs everything deterministically and writes into one directory. Each
artefact is written as soon as its runs are done (and report.md rewritten), so a failure
late in the run keeps what was written before it.
"""

from __future__ import annotations

import logging
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from symtdc import __version__
from symtdc import _validate as v
from symtdc._outputs import check_output_dir, write_atomic
from symtdc.controllers import default_gains
from symtdc.defaults import TIME
from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.lemma2 import Region, check_lemma2
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.reproduction import erratum, studies
from symtdc.reproduction.figures import write_figures
from symtdc.reproduction.paper_values import TABLE1
from symtdc.reproduction.report import ReportParts, render
from symtdc.reproduction.runs import Case, Outcome, run_case, run_study
from symtdc.reproduction.tables import write_csv, write_json, write_rows, write_table1

log = logging.getLogger(__name__)

#: the three controllers of Table 1, with the paper's presets
MAIN: tuple[str, ...] = tuple(TABLE1)
#: files only the optional studies write; removed from --out when the study is not run,
#: so that a folder reused after an earlier run never shows a study report.md calls "not run"
OPTIONAL_FILES: dict[str, tuple[str, ...]] = {
    "sensitivity": ("sensitivity.csv",),
    "noise": ("noise.csv", "noise_error.png", "noise_torque.png"),
    # the tune_<controller> folders stay: they are the resumable state of the searches
    "tuned": ("tuned.csv", "tuned.md", "pareto.png"),
}


@dataclass(frozen=True)
class Reproduction:
    """What :func:`reproduce` wrote and found."""

    out: Path
    main: dict[str, Outcome]
    ablation: list[Outcome]
    sensitivity: list[Outcome]
    noise: list[Outcome]
    files: list[Path]
    seconds: float


def reproduce(
    out: str | Path,
    *,
    time_s: float = TIME,
    sensitivity: bool = False,
    noise: bool = False,
    tuned: bool = False,
    quick: bool = False,
) -> Reproduction:
    """Run the paper's scenario and write the reproduction into ``out``.

    Parameters
    ----------
    out
        Output directory (created).
    time_s
        Horizon (s) of every run; the paper's figures suggest 10 s.
    sensitivity, noise
        Add Remark 4's study and the sensor study.
    tuned, quick
        Add the like-for-like tuned comparison under Lemma 1
        (:mod:`symtdc.reproduction.tuned`), with the quick (CI) budget.

    One INFO line per run goes to this module's logger.
    """
    t_start = time.perf_counter()
    if quick and not tuned:
        raise ParameterError("--quick: applies to --tuned only")
    v.scalar("time", time_s, sign="positive")
    Experiment.from_fields(time=time_s).resolve()  # horizon checks before any run
    outdir = check_output_dir("--out", out)
    for study_name, wanted in (("sensitivity", sensitivity), ("noise", noise), ("tuned", tuned)):
        if not wanted:
            for name in OPTIONAL_FILES[study_name]:
                (outdir / name).unlink(missing_ok=True)  # stale, from an earlier run
    files: list[Path] = []
    plan = (
        len(MAIN)
        + len(erratum.cases(time_s))
        + len(studies.ablation_cases(Experiment()))
        + (15 if sensitivity else 0)
        + (12 if noise else 0)
    )
    done = [0]

    def report(o: Outcome) -> Outcome:
        done[0] += 1
        log.info("[%2d/%d] %s: %s (%.1f s)", done[0], plan, o.label, o.status, o.seconds)
        return o

    def study(cases: list[Case], traces: bool = False) -> list[Outcome]:
        return [report(o) for o in run_study(cases, traces)]

    main = {
        name: report(run_case(Case(name, Experiment.from_fields(controller=name, time=time_s))))
        for name in MAIN
    }
    model = build_model("printed")
    lagrange = build_model("lagrange", 2)
    params = ArmParams.paper()
    region = Region(time=min(time_s, 1.0))  # q_d = sin 2πt repeats every second
    lemma2 = {
        name: {
            m.name: check_lemma2(
                m, params, default_gains(name, 2).values()["Mbar"], region=region, optimise=False
            )
            for m in (model, lagrange)
        }
        for name in MAIN
    }
    files += [outdir / "table1.csv", outdir / "table1.md"]
    t1 = write_table1(main, outdir)
    files += write_figures(main, outdir)
    header = (
        f"symtdc {__version__}, CasADi {casadi.__version__}, numpy {np.__version__}, "
        f"Python {platform.python_version()}. Scenario: q_d = sin 2πt on both joints, "
        f"{time_s:g} s at h = L = 1 ms, model `printed` (eq. (48) as printed), the paper's "
        "gains for each controller. Regenerate with `symtdc paper --out DIR`."
    )
    parts = ReportParts(header, main, t1, lemma2)
    files.append(_write_report(outdir, parts))
    files.append(write_json(outdir / "runs.json", main.values()))

    evidence = erratum.evidence(study(erratum.cases(time_s)))
    parts.erratum = evidence
    files.append(write_csv(outdir / "erratum.csv", erratum.HEADER, [e.row() for e in evidence]))
    _write_report(outdir, parts)

    base = Experiment.from_fields(controller="velocity-free", time=time_s)
    ablation = study(studies.ablation_cases(base))
    parts.ablation = ablation
    files.append(write_rows(outdir / "ablation.csv", ablation))
    _write_report(outdir, parts)

    sens: list[Outcome] = []
    if sensitivity:
        nominal, *sens = study(studies.sensitivity_cases(base))
        parts.sensitivity = studies.sensitivity_section(nominal, sens)
        ran = [o for o in sens if o.invalid is None]
        files.append(write_rows(outdir / "sensitivity.csv", [nominal, *ran]))
        _write_report(outdir, parts)

    noise_out: list[Outcome] = []
    if noise:
        noise_out = study(studies.noise_cases(time_s), traces=True)
        files += studies.noise_figures(noise_out, outdir)
        files.append(write_rows(outdir / "noise.csv", noise_out, chatter=True))
        parts.noise = studies.noise_section(noise_out)
        _write_report(outdir, parts)
    if tuned:
        from symtdc.reproduction.tuned import run_tuned, section

        t_tuned = time.perf_counter()
        study_t = run_tuned(outdir, time_s, quick=quick)
        files += study_t.files
        parts.tuned = section(study_t)
        parts.notes.append(f"tuned comparison: {time.perf_counter() - t_tuned:.1f} s")
        _write_report(outdir, parts)
    note = _undefined_note([*main.values(), *ablation, *sens, *noise_out])
    if note:
        parts.notes.append(note)
    secs = time.perf_counter() - t_start
    parts.notes.append(f"wall time {secs:.1f} s for {done[0]} runs")
    _write_report(outdir, parts)
    return Reproduction(outdir, main, ablation, sens, noise_out, sorted(set(files)), secs)


def _write_report(outdir: Path, parts: ReportParts) -> Path:
    return write_atomic(outdir / "report.md", render(parts))


def _undefined_note(outcomes: list[Outcome]) -> str | None:
    """A report note when some metrics are undefined (NaN): too short a horizon."""
    bad = sorted(
        {k for o in outcomes for k, vals in o.metrics.items() if not np.all(np.isfinite(vals))}
    )
    if not bad:
        return None
    return (
        f"undefined metrics ({', '.join(bad)}): the horizon is too short for them (the "
        "chatter needs two samples, the others one); they are null in runs.json and nan in "
        "the CSV files"
    )
