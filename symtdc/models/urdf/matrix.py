"""The stability matrix of docs/robots.md: every arm × controller × measurement, 10 s.

``.venv/bin/python -m symtdc.models.urdf.matrix`` runs the paper's arm and every robot
of :data:`~symtdc.models.urdf.robots.ROBOTS` with every controller of the table on its
default velocity source (velocity-free on its observer) and each measurement, compiled,
over the scenario's horizon, and prints the table of docs/robots.md ("Stability matrix"):
the largest e_abs_max over the joints, or the time of divergence. ``tests/test_robot_
matrix.py`` runs it and checks the docs' numbers against it.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

ARMS: tuple[str, ...] = ("paper", "panda", "ur5", "ur10", "z1", "double_pendulum")
MEASUREMENTS: tuple[str, ...] = ("ideal", "difference")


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
    from symtdc.errors import DivergenceError
    from symtdc.experiment import Experiment

    kw: dict[str, object] = {"controller": controller, "measurement": measurement}
    if arm != "paper":
        kw["robot"] = arm
    try:
        res = Experiment(compiled=True, time=10.0, **kw).run(cache=cache)
        at = None
    except DivergenceError as exc:
        res, at = exc.result, exc.time
    return Cell(arm, controller, measurement, float(max(res.metrics["e_abs_max"])), at)


def run_matrix(arms: tuple[str, ...] = ARMS, cache: str | None = None) -> list[Cell]:
    """Every cell of the matrix for ``arms``."""
    from symtdc.controllers.table import CONTROLLER_NAMES

    return [
        run_cell(a, c, m, cache) for a in arms for c in CONTROLLER_NAMES for m in MEASUREMENTS
    ]


def cell_text(cell: Cell) -> str:
    """3 significant digits, or the divergence."""
    if cell.diverged_at is not None:
        return f"diverged at {cell.diverged_at:.2f} s"
    return f"{cell.e_max:.3g}"


def table(cells: list[Cell]) -> str:
    """The markdown table: one row per arm and measurement, one column per controller."""
    from symtdc.controllers.table import CONTROLLER_NAMES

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


def main(argv: list[str] | None = None) -> int:
    """Print the table for the arms named in ``argv`` (default: all)."""
    arms = tuple(argv) if argv else ARMS
    print(table(run_matrix(arms)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
