"""The unmodeled-dynamics study: every controller on the MuJoCo Panda, nominal and with
dynamics the controller does not know (docs/mujoco.md, "The unmodeled-dynamics study").

Each controller of the table runs its default Panda scenario twice on the MuJoCo plant:
on the nominal plant (the URDF as symtdc's own model has it) and on the perturbed plant
of :data:`PERTURBED` (damping, armature and friction loss on every joint, a payload at
the hand's TCP). ``pd-gravity`` is the baseline. The study writes ``unmodeled.csv``
(e_max per joint and plant), ``unmodeled.md`` (the same table, with the ratio of
perturbed to nominal) and ``unmodeled.png``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from symtdc import _validate as v
from symtdc._outputs import atomic_open, check_output_dir, write_atomic
from symtdc.defaults import TIME
from symtdc.experiment import Experiment
from symtdc.reproduction.runs import Case, run_case
from symtdc.reproduction.tables import markdown, write_csv
from symtdc.simulation.plant import PlantOptions

log = logging.getLogger(__name__)

#: the perturbed plant's unmodeled dynamics (--unmodeled values)
PERTURBED: dict[str, tuple[float, ...]] = {
    "damping": (1.0,),
    "armature": (0.1,),
    "frictionloss": (0.5,),
    "payload": (2.0,),
}
#: the study's robot
ROBOT = "panda"


@dataclass(frozen=True)
class StudyRow:
    """One run: controller, plant (``nominal`` or ``perturbed``), status, e_max per joint."""

    controller: str
    plant: str
    status: str
    e_abs_max: tuple[float, ...]


def study_unmodeled(
    out: str | Path,
    *,
    time: float = TIME,
    controllers: tuple[str, ...] | None = None,
) -> list[Path]:
    """Run the study and write its files into ``out``; returns their paths (one INFO
    line per run). The horizon and the folder are checked before any run."""
    from symtdc.controllers import CONTROLLER_NAMES

    v.scalar("time", time, sign="positive")
    Experiment.from_fields(time=time)  # a horizon that is not a whole number of samples
    outdir = check_output_dir("study --out", out)
    rows: list[StudyRow] = []
    for name in controllers or CONTROLLER_NAMES:
        for plant, unmodeled in (("nominal", {}), ("perturbed", PERTURBED)):
            log.info("%s on the %s MuJoCo plant", name, plant)
            exp = Experiment.from_fields(
                robot=ROBOT,
                controller=name,
                time=time,
                plant=PlantOptions(name="mujoco", unmodeled=unmodeled),
            )
            o = run_case(Case(name, exp))
            status = "ok" if o.diverged_at is None else f"diverged at t = {o.diverged_at:.4g} s"
            rows.append(StudyRow(name, plant, status, tuple(o.metrics["e_abs_max"])))
    return [_csv(outdir, rows), _markdown(outdir, rows), _plot(outdir, rows)]


def _csv(outdir: Path, rows: list[StudyRow]) -> Path:
    head = ["controller", "plant", "status", *(f"e_abs_max_{i + 1}" for i in _joints(rows))]
    cells = [[r.controller, r.plant, r.status, *map(repr, r.e_abs_max)] for r in rows]
    return write_csv(outdir / "unmodeled.csv", head, cells)


def _joints(rows: list[StudyRow]) -> range:
    return range(len(rows[0].e_abs_max))


def _markdown(outdir: Path, rows: list[StudyRow]) -> Path:
    nominal = {r.controller: r for r in rows if r.plant == "nominal"}
    cells = []
    for r in rows:
        label = r.plant if r.status == "ok" else f"{r.plant} ({r.status})"
        cells.append([r.controller, label, *(f"{x:.3g}" for x in r.e_abs_max)])
        if r.plant == "perturbed" and r.controller in nominal:
            ratio = [f"{p / q:.3g}x" if q > 0 else "-"
                     for p, q in zip(r.e_abs_max, nominal[r.controller].e_abs_max, strict=True)]
            cells.append([r.controller, "ratio", *ratio])  # fmt: skip
    table = markdown(["controller", "plant", *(f"e_max {i + 1}" for i in _joints(rows))], cells)
    perturbed = ", ".join(f"{k} {v[0]:g}" for k, v in PERTURBED.items())
    text = (
        f"e_max = max_k |e_i(t_k)| (rad) per joint of the MuJoCo {ROBOT}; perturbed plant: "
        f"{perturbed} (damping N m s/rad, armature kg m^2, frictionloss N m per joint, "
        "payload kg at the payload frame)\n\n" + table
    )
    return write_atomic(outdir / "unmodeled.md", text)


def _plot(outdir: Path, rows: list[StudyRow]) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(dict.fromkeys(r.controller for r in rows))
    n = len(rows[0].e_abs_max)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    width = 0.8 / len(names)
    x = np.arange(n)
    for ax, plant in zip(axes, ("nominal", "perturbed"), strict=True):
        for j, name in enumerate(names):
            r = next(r for r in rows if r.controller == name and r.plant == plant)
            vals = np.asarray(r.e_abs_max)
            label = name if r.status == "ok" else f"{name} (diverged)"
            ax.bar(x + (j - (len(names) - 1) / 2) * width, vals, width, label=label)
        ax.set_yscale("log")
        ax.set_xticks(x, [f"joint {i + 1}" for i in range(n)])
        ax.set_title(f"{plant} MuJoCo plant")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel("e_max = max |q_d - q| (rad)")
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(names), fontsize="small")
    fig.suptitle(
        f"MuJoCo {ROBOT}: perturbed = damping 1, armature 0.1, friction loss 0.5 per joint, "
        "2 kg payload"
    )
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    path = outdir / "unmodeled.png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, dpi=110, format="png")
    plt.close(fig)
    return path
