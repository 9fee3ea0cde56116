"""Markdown and CSV tables of the reproduction."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path

from symtdc._outputs import atomic_open, write_atomic
from symtdc.reproduction.paper_values import TABLE1, TITLES
from symtdc.reproduction.runs import Outcome
from symtdc.simulation.result import finite_or_null


def markdown(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _cell(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[object]]) -> Path:
    """Write a CSV with a header row (atomically: a failed write leaves the old file)."""
    with atomic_open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def _range(lo: float, hi: float) -> str:
    return f"{lo:.4g}–{hi:.4g}"


def write_table1(outcomes: dict[str, Outcome], out: Path) -> str:
    """Write ``table1.csv`` and ``table1.md`` (ours beside the paper's); return the markdown."""
    header = [
        "controller", "status",
        "e_r1 ours (rad)", "e_r1 paper (rad)", "e_r2 ours (rad)", "e_r2 paper (rad)",
        "e_rms1 (rad)", "e_rms2 (rad)", "max abs τ1 (N m)", "max abs τ2 (N m)",
        "TV(tau1) (N m)", "TV(tau2) (N m)",
    ]  # fmt: skip
    csv_rows, md_rows = [], []
    for name, o in outcomes.items():
        m = o.metrics
        paper = TABLE1[name]
        rest = [*m["e_rms"][:2], *m["tau_abs_max"][:2], *m["tau_tv"][:2]]
        csv_rows.append([
            name, o.status,
            m["e_abs_min"][0], m["e_abs_max"][0], paper[0][0], paper[0][1],
            m["e_abs_min"][1], m["e_abs_max"][1], paper[1][0], paper[1][1], *rest,
        ])  # fmt: skip
        md_rows.append([
            TITLES[name], o.status,
            _range(m["e_abs_min"][0], m["e_abs_max"][0]), _range(*paper[0]),
            _range(m["e_abs_min"][1], m["e_abs_max"][1]), _range(*paper[1]), *rest,
        ])  # fmt: skip
    csv_header = [
        "controller", "status",
        "e_min1", "e_max1", "paper_e_min1", "paper_e_max1",
        "e_min2", "e_max2", "paper_e_min2", "paper_e_max2",
        "e_rms1", "e_rms2", "tau_abs_max1", "tau_abs_max2", "tau_tv1", "tau_tv2",
    ]  # fmt: skip
    write_csv(out / "table1.csv", csv_header, csv_rows)
    md = markdown(header, md_rows)
    (out / "table1.md").write_text(
        "# Table 1: position tracking error e_r = |e|min–|e|max, ours beside the paper's\n\n" + md
    )
    return md


ROW_HEADER = ["case", "status", "diverged_at", "e_max1", "e_max2", "e_rms1", "e_rms2",
              "tau_abs_max1", "tau_abs_max2", "tau_tv1", "tau_tv2", "wall_s"]  # fmt: skip


def _row(o: Outcome) -> list[object]:
    m = o.metrics
    return [
        o.label, "ok" if o.diverged_at is None else "diverged",
        "" if o.diverged_at is None else o.diverged_at,
        *m["e_abs_max"], *m["e_rms"], *m["tau_abs_max"], *m["tau_tv"], round(o.seconds, 3),
    ]  # fmt: skip


def write_rows(path: Path, outcomes: list[Outcome], chatter: bool = False) -> Path:
    """One CSV row per outcome (:data:`ROW_HEADER`, with the chatter if asked)."""
    header = ROW_HEADER + (["chatter1", "chatter2"] if chatter else [])
    rows = [_row(o) + (o.metrics["tau_chatter"] if chatter else []) for o in outcomes]
    return write_csv(path, header, rows)


def write_json(path: Path, outcomes: object) -> Path:
    """Every outcome with its status and summary, as JSON; a metric that is undefined for
    the run (NaN, such as the chatter of a one-sample run) is written as null."""
    data = [
        {"case": o.label, "status": o.status, "diverged_at": o.diverged_at,
         "metrics": o.result.summary() if o.result is not None else o.metrics}
        for o in outcomes  # type: ignore[attr-defined]
    ]  # fmt: skip
    text = json.dumps(finite_or_null(data), indent=2, allow_nan=False, default=str)
    return write_atomic(path, text + "\n")
