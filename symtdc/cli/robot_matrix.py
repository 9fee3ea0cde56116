"""The stability matrix of docs/robots.md: every arm × controller × measurement, 10 s.

``.venv/bin/python -m symtdc.cli.robot_matrix`` runs the paper's arm and every robot
of :data:`~symtdc.models.urdf.robots.ROBOTS` with every controller of the table on its
default velocity source (velocity-free on its observer) and each measurement, compiled,
over the scenario's horizon, and prints the tables of docs/robots.md ("Stability
matrix"): the largest e_abs_max over the joints, or the time of divergence, and each
robot's certificates for its velocity-free loop on encoders (Lemma 2, Lemma 1, the
sampled TDE loop). ``tests/test_robot_matrix.py`` recomputes both and checks the docs'
numbers against them.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from symtdc.controllers import CONTROLLER_NAMES, MEASUREMENTS
from symtdc.defaults import TIME
from symtdc.errors import DivergenceError
from symtdc.experiment import Experiment
from symtdc.models.urdf.robots import ROBOT_NAMES, ROBOTS

#: the paper's arm, then every robot of the robot table
ARMS: tuple[str, ...] = ("paper", *ROBOT_NAMES)


@dataclass(frozen=True)
class Cell:
    """One run: the largest e_abs_max (rad) and the divergence time (None: none)."""

    arm: str
    controller: str
    measurement: str
    e_max: float
    diverged_at: float | None


def run_cell(arm: str, controller: str, measurement: str, cache: str | None = None) -> Cell:
    """One 10 s compiled run of the matrix (``arm`` "paper": the default model)."""
    kw: dict[str, object] = {"controller": controller, "measurement": measurement}
    if arm != "paper":
        kw["robot"] = arm
    try:
        res = Experiment.from_fields(compiled=True, time=TIME, **kw).run(cache=cache)
        at = None
    except DivergenceError as exc:
        res, at = exc.result, exc.time
    return Cell(arm, controller, measurement, float(max(res.metrics["e_abs_max"])), at)


def run_matrix(arms: tuple[str, ...] = ARMS, cache: str | None = None) -> list[Cell]:
    """Every cell of the matrix for ``arms``."""
    return [run_cell(a, c, m, cache) for a in arms for c in CONTROLLER_NAMES for m in MEASUREMENTS]


def cell_text(cell: Cell) -> str:
    """3 significant digits, or the divergence."""
    if cell.diverged_at is not None:
        return f"diverged at {cell.diverged_at:.2f} s"
    return f"{cell.e_max:.3g}"


def table(cells: list[Cell]) -> str:
    """The markdown table: one row per arm and measurement, one column per controller."""
    by = {(c.arm, c.controller, c.measurement): c for c in cells}
    lines = [
        "| arm | measurement | " + " | ".join(CONTROLLER_NAMES) + " |",
        "|---|---|" + "---|" * len(CONTROLLER_NAMES),
    ]
    for arm in dict.fromkeys(c.arm for c in cells):
        for m in MEASUREMENTS:
            row = [cell_text(by[(arm, c, m)]) for c in CONTROLLER_NAMES]
            lines.append(f"| {arm} | {m} | " + " | ".join(row) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class Certificates:
    """A robot's certificates for velocity-free on its observer with ``difference``."""

    robot: str
    KS: float
    lemma2: tuple[float, float]
    lemma1_holds: bool
    #: condition 3's margin η = k1 − R
    eta: float
    lam_range: tuple[float, float]
    stable: tuple[float, float]
    radius: float


def certificates(robot: str) -> Certificates:
    """The certificates ``simulate --robot ROBOT --controller velocity-free --measurement
    difference`` reports, as numbers."""
    from symtdc.lmi.robots import run_certificates
    from symtdc.models.urdf.scenario import lemma2_range

    exp = Experiment.from_fields(robot=robot, controller="velocity-free", measurement="difference")
    res = exp.resolve()
    Ms, rep, loop = run_certificates(exp, res)
    Mbar = np.asarray(res.gains.values()["Mbar"], dtype=float)
    assert rep is not None and loop.lam_lower is not None and loop.lam_limit is not None
    eta = rep.condition(3).margin  # condition 3 always has its margin
    assert eta is not None
    return Certificates(
        robot, ROBOTS[robot].KS, lemma2_range(Ms, Mbar), rep.holds, float(eta), loop.lam_range,
        (loop.lam_lower, loop.lam_limit), loop.radius,
    )  # fmt: skip


def certificates_table(rows: list[Certificates]) -> str:
    """The markdown table of :func:`certificates` for each robot."""
    lines = [
        "| robot | K_S | Lemma 2: ‖I − M⁻¹M̄‖₂ | Lemma 1 (5 conditions): η = k1 − R "
        "| eig(M⁻¹M̄) | loop stable for eig in | spectral radius |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in rows:
        verdict = "holds" if c.lemma1_holds else "fails"
        lines.append(
            f"| {c.robot} | {c.KS:g} | {c.lemma2[0]:.4f} – {c.lemma2[1]:.4f} "
            f"| {verdict}, {c.eta:.4f} | {c.lam_range[0]:.4f} – {c.lam_range[1]:.4f} "
            f"| ({c.stable[0]:.4f}, {c.stable[1]:.4f}) | {c.radius:.6f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print both tables for the arms named in ``argv`` (default: all)."""
    arms = tuple(argv) if argv else ARMS
    print(table(run_matrix(arms)))
    print()
    print(certificates_table([certificates(a) for a in arms if a != "paper"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
