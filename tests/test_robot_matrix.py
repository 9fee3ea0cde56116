"""Every arm with every controller under each sensing runs its 10 s scenario (docs/robots.md,
"Stability matrix"), and the sampled TDE loop condition explains the old divergence."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from symtdc.cli.robot_matrix import ARMS, MEASUREMENTS, cell_text, run_cell, run_matrix

DOC = Path(__file__).resolve().parents[1] / "docs" / "robots.md"
#: the divergence of the former design: double pendulum, velocity-free, encoders
OLD_DP_MBAR = (0.000369, 0.000369)


def _doc_certificates() -> dict[str, list[str]]:
    text = DOC.read_text().split("## Stability matrix", 1)[1].split("No run diverges", 1)[0]
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| (\w+) \| ([0-9.]+) \| (.*) \|$", line)
        if m:
            rows[m.group(1)] = [m.group(2), *[c.strip() for c in m.group(3).split("|")]]
    return rows


def _check_certificate_row(robot: str) -> None:
    """The docs' row of ``robot`` is the recomputed one (same 4–6 printed digits)."""
    from symtdc.cli.robot_matrix import certificates, certificates_table

    want = certificates_table([certificates(robot)]).splitlines()[-1]
    row = _doc_certificates()[robot]
    assert want == f"| {robot} | " + " | ".join(row) + " |"
    c = certificates(robot)
    assert c.lemma1_holds and c.lemma2[1] < 1 and c.radius < 1
    assert c.stable[0] < c.lam_range[0] and c.lam_range[1] < c.stable[1]


def test_docs_certificates_double_pendulum():
    _check_certificate_row("double_pendulum")


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["panda", "ur5", "ur10", "z1"])
def test_docs_certificates(robot):
    _check_certificate_row(robot)


def _doc_table() -> dict[tuple[str, str], list[str]]:
    text = DOC.read_text().split("## Stability matrix", 1)[1].split("No run diverges", 1)[0]
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| (\w+) \| (ideal|difference) \| (.*) \|$", line)
        if m:
            rows[(m.group(1), m.group(2))] = [c.strip() for c in m.group(3).split("|")]
    return rows


def test_docs_table_covers_the_matrix():
    from symtdc.controllers.table import CONTROLLER_NAMES

    rows = _doc_table()
    assert set(rows) == {(a, m) for a in ARMS for m in MEASUREMENTS}
    assert all(len(r) == len(CONTROLLER_NAMES) for r in rows.values())
    assert not any("diverged" in c for r in rows.values() for c in r)


def test_double_pendulum_velocity_free_on_encoders(tmp_path):
    """The short representative run: with the scenario's M̄ and observer gains the
    velocity-free loop on encoders runs 10 s; with the former M̄ and the paper's observer
    gains (λ_max 0.98 > λ_lim = 0.80) it diverges, and the sampled TDE loop condition
    says so before any run."""
    from symtdc.controllers import ObserverGains
    from symtdc.errors import DivergenceError
    from symtdc.experiment import Experiment
    from symtdc.models.urdf.robots import ROBOTS
    from symtdc.models.urdf.scenario import loop_limit

    paper = ObserverGains.paper().values()
    old_observer = {k: list(x) if isinstance(x, tuple) else [x] for k, x in paper.items()}
    cell = run_cell("double_pendulum", "velocity-free", "difference", str(tmp_path))
    assert cell.diverged_at is None and cell.e_max < 0.1
    exp = Experiment.from_fields(
        robot="double_pendulum", controller="velocity-free", measurement="difference",
        compiled=True, time=10.0, sets={"Mbar": list(OLD_DP_MBAR), **old_observer},
    )  # fmt: skip
    with pytest.raises(DivergenceError):
        exp.run(cache=str(tmp_path))
    from symtdc.lemma2 import trajectory_samples
    from symtdc.models.urdf.robots import load_robot
    from symtdc.models.urdf.scenario import inertia_samples
    from symtdc.reference import Reference
    from symtdc.sampled_tde import eig_range

    model = load_robot("double_pendulum")
    ref = Reference.parse(exp.resolve().reference.text, 2)
    _, Qt = trajectory_samples(ref, 10.0, 0.025)
    Ms = inertia_samples(model, Qt.T, model.theta_default)
    old_lim = loop_limit(2, paper)
    lim = loop_limit(2, ROBOTS["double_pendulum"].observer)
    assert eig_range(Ms, np.array(OLD_DP_MBAR))[1] > old_lim
    assert eig_range(Ms, np.array(ROBOTS["double_pendulum"].Mbar))[1] < lim


@pytest.mark.slow
def test_panda_velocity_free_on_encoders_runs_its_horizon():
    """The host side of README's Panda PIL command: velocity-free with difference
    sensing (what codegen exports) runs the scenario's whole horizon."""
    cell = run_cell("panda", "velocity-free", "difference")
    assert cell.diverged_at is None and cell.e_max < 0.1


@pytest.mark.slow
def test_matrix_runs_and_docs_numbers_are_true():
    """6 arms × 6 controllers × 2 measurements, 10 s compiled: no divergence, and the
    docs' e_max within 2 % (3 printed digits; compiled code may round differently)."""
    cells = run_matrix()
    assert not [c for c in cells if c.diverged_at is not None]
    rows = _doc_table()
    from symtdc.controllers.table import CONTROLLER_NAMES

    for c in cells:
        shown = rows[(c.arm, c.measurement)][CONTROLLER_NAMES.index(c.controller)]
        assert float(shown) == pytest.approx(c.e_max, rel=2e-2), (c, cell_text(c))
