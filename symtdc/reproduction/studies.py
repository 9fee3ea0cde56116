"""The open-choice ablation, Remark 4's sensitivity study and the sensor-noise study.

Each study is a list of :class:`~symtdc.reproduction.runs.Case`; the orchestrator runs
them and the functions here turn the outcomes into tables and figures.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from symtdc.controllers import default_gains
from symtdc.experiment import Experiment
from symtdc.lemma2 import Region, check_lemma2
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.reproduction.runs import Case, Outcome
from symtdc.reproduction.tables import markdown

#: the parameters of Remark 4, and whether each belongs to the law or the observer
REMARK4: tuple[str, ...] = ("alpha", "beta", "psi", "k1", "k2", "k3", "gamma")


def ablation_cases(base: Experiment) -> list[Case]:
    """The proposed control with one open choice changed at a time."""
    w = 2 * np.pi
    changes: list[tuple[str, dict[str, object], str]] = [
        ("baseline", {}, "printed model, ideal measurement, F = paper, eq. (14) printed, q̇(0) = 0"),
        (
            "measurement = difference",
            {"measurement": "difference"},
            "(3), (4): q̈_{t−L} for F from differences of q",
        ),
        ("F = tde", {"observer_f": "tde"}, "(18): F with the current torque"),
        ("F = model", {"observer_f": "model"}, "(18): F from the symbolic model"),
        ("eq. (14) = plestan", {"adaptive": "plestan"}, "(14): ref. [9]'s family of laws"),
        ("eq. (14) = s-only", {"adaptive": "s-only"}, "(14): K̂̇ = (ψ/α) abs(S), the − ε dropped"),
        ("estimate = derivative", {"observer_estimate": "derivative"}, "(21): q̇̂ = x̂̇1, q̈̂ = x̂̇2"),
        ("q̇(0) = q̇_d(0)", {"dq0": (w, w)}, "§5: initial velocity on the reference"),
        ("model = lagrange", {"model": "lagrange"}, "(48): the consistent model"),
        ("cold start", {"warm_start": False}, "(3): zeroed histories used as they are"),
        (
            "no observer (age)",
            {"controller": "age", "velocity": "measured"},
            "(15): same law, measured q̇, q̈",
        ),
    ]
    out = [Case(label, base.replace(**kw), note) for label, kw, note in changes]
    agsm = dataclasses.replace(base, controller="agsm", velocity=None)
    for label, mbar, note in (
        ("agsm, M̄ as printed", (1.0, 0.9), "§5, [9]: M̄ = diag{1, 0.9} as printed"),
        ("agsm, M̄ erratum", (0.1, 0.09), "§5, [9]: M̄ = diag{0.1, 0.09}, the erratum"),
    ):
        worst = check_lemma2(build_model(base.model), ArmParams.default(2), mbar,
                             region=Region(time=1.0), optimise=False).worst.norm  # fmt: skip
        cause = "fails" if worst >= 1 else "holds"
        out.append(Case(label, agsm, f"{note}; Lemma 2 {cause}, worst ‖I − M⁻¹M̄‖₂ = {worst:.3f}",
                        {"Mbar": mbar}))  # fmt: skip
    return out


def sensitivity_cases(base: Experiment) -> list[Case]:
    """Remark 4: each of α, β, ψ, k1, k2, k3, γ times 10 and divided by 10 (one sweep)."""
    values = default_gains(base.controller, 2).as_dict()
    cases = [Case("nominal", base)]
    for name in REMARK4:
        for factor, tag in ((10.0, "×10"), (0.1, "÷10")):
            value = float(values[name]) * factor
            cases.append(Case(f"{name} {tag}", base, f"{name} = {value:g}", {name: value}))
    return cases


#: a change of e_max within this relative band counts as unchanged
SAME_BAND = 0.01


def classify(base: list[float], o: Outcome, band: float = SAME_BAND) -> str:
    """``diverged``, ``both larger``, ``unchanged``, ``smaller`` or ``mixed``, against
    the nominal e_max per joint; within ``band`` (relative) is unchanged."""
    if o.diverged_at is not None:
        return "diverged"
    rel = np.array(o.e_max()) / np.array(base) - 1.0
    if np.all(rel > band):
        return "both larger"
    if np.all(np.abs(rel) <= band):
        return "unchanged"
    if np.all(rel < band):
        return "smaller"
    return "mixed"


def remark4_verdict(nominal: Outcome, changed: list[Outcome]) -> tuple[int, int, str]:
    """How many one-at-a-time changes made both joints' e_max larger (or diverged)."""
    base = nominal.e_max()
    verdicts = [classify(base, o) for o in changed if o.invalid is None]
    worse = sum(v in ("both larger", "diverged") for v in verdicts)
    unchanged = verdicts.count("unchanged")
    skipped = len(changed) - len(verdicts)
    holds = worse == len(verdicts) and skipped == 0
    text = (
        "Remark 4 claims that multiplying or dividing any of α, β, ψ, k1, k2, k3, γ by ten makes "
        "both joints' errors larger. In our implementation both errors grew by more than "
        f"{100 * SAME_BAND:g} % (or the run diverged) in {worse} of the {len(verdicts)} changes "
        f"that could be run, and {unchanged} left both within {100 * SAME_BAND:g} %"
        + (f"; {skipped} could not be run (see the table)" if skipped else "")
        + (". The claim holds here." if holds else ". The claim does not hold here.")
    )
    return worse, len(verdicts), text


#: the sensors of the noise study, as sweep changes
SENSORS: tuple[tuple[str, dict[str, float]], ...] = (
    ("clean", {}),
    ("4096-count encoder", {"encoder_counts": 4096}),
    ("encoder + noise 1e-3 rad", {"encoder_counts": 4096, "noise_std": 1e-3}),
)


def noise_cases(time: float, seed: int = 1) -> list[Case]:
    """Conventional TDC on differenced q against the velocity-free control, per sensor:
    one sweep over the sensors per controller."""
    controllers = [
        ("tdc, differenced q̇, q̈", {"controller": "tdc", "measurement": "difference"}),
        ("age, differenced q̇, q̈", {"controller": "age", "measurement": "difference"}),
        (
            "velocity-free, F = paper on differences",
            {"controller": "velocity-free", "measurement": "difference"},
        ),
        ("velocity-free, F = model", {"controller": "velocity-free", "observer_f": "model"}),
    ]
    cases = []
    for s_label, s_kw in SENSORS:
        for c_label, c_kw in controllers:
            exp = Experiment.from_fields(time=time, seed=seed, **c_kw)
            cases.append(Case(f"{c_label} | {s_label}", exp, changes=dict(s_kw)))
    return cases


def noise_figures(outcomes: list[Outcome], out: Path) -> list[Path]:
    """Error and torque-chatter figures of the noise study."""
    paths = []
    by = {tuple(o.label.split(" | ")): o for o in outcomes}
    ctrls, sensors = (list(dict.fromkeys(key[i] for key in by)) for i in (0, 1))
    for kind in ("error", "torque"):
        fig, axes = plt.subplots(
            len(sensors), 1, figsize=(8, 2.6 * len(sensors)), sharex=True, constrained_layout=True
        )
        axes = np.atleast_1d(axes)
        for ax, s in zip(axes, sensors, strict=True):
            for c in ctrls:
                o = by[(c, s)]
                y = o.signal("e" if kind == "error" else "tau")[:, 0]
                label = c + ("" if o.diverged_at is None else " (diverged)")
                ax.plot(o.signal("t"), y, lw=0.8, label=label)
            ax.set_title(s, fontsize=9)
            ax.set_ylabel("e1 (rad)" if kind == "error" else "τ1 (N m)")
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("t (s)")
        fig.suptitle(
            "Sensor study: joint 1 " + ("tracking error" if kind == "error" else "torque (chatter)")
        )
        path = out / f"noise_{kind}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def sensitivity_section(nominal: Outcome, sens: list[Outcome]) -> str:
    """The report's section on Remark 4's study: a table against nominal, the verdict."""
    base = nominal.e_max()
    rows: list[list[object]] = [["nominal", "", nominal.status, base[0], base[1], ""]]
    for o in sens:
        if o.invalid is not None:
            rows.append([o.label, o.case.note, o.status, "", "", ""])
            continue
        e = o.e_max()
        rows.append([o.label, o.case.note, o.status, e[0], e[1], classify(base, o)])
    table = markdown(
        ["change", "value", "status", "e_max1 (rad)", "e_max2 (rad)", "against nominal"], rows
    )
    _, _, verdict = remark4_verdict(nominal, sens)
    return table + "\n" + verdict + "\n"


def noise_section(outs: list[Outcome]) -> str:
    """The report's section on the sensor study."""
    rows = []
    for o in outs:
        ctrl, sensor = o.label.split(" | ")
        e, ch = o.e_max(), o.metrics["tau_chatter"]
        rows.append([sensor, ctrl, o.status, e[0], e[1], o.metrics["e_rms"][0], ch[0], ch[1]])
    table = markdown(
        ["sensor", "controller", "status", "e_max1 (rad)", "e_max2 (rad)", "e_rms1 (rad)",
         "chatter1 (N m)", "chatter2 (N m)"], rows,
    )  # fmt: skip
    return (
        table + "\nChatter is the RMS of the sample-to-sample torque change. Figures: "
        "`noise_error.png`, `noise_torque.png`.\n"
    )
