"""The sweep's table: appended batch by batch, read back to resume, summarised in plots."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from symtdc.errors import ParameterError
from symtdc.sweep.runner import Row


def finished_cases(path: Path) -> set[int]:
    """Ids of the cases already in the table (for ``--resume``)."""
    if not path.exists():
        return set()
    try:
        with open(path, newline="") as fh:
            return {int(r["case"]) for r in csv.DictReader(fh) if r.get("case") not in (None, "")}
    except (OSError, ValueError, KeyError, csv.Error) as exc:
        raise ParameterError(f"--resume: cannot read {path} as a sweep table ({exc})") from None


class TableWriter:
    """Appends rows to a CSV whose header is fixed by the first row ever written."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.header: list[str] | None = None
        if path.exists() and path.stat().st_size:
            with open(path, newline="") as fh:
                self.header = next(csv.reader(fh), None)

    def append(self, rows: Sequence[Row]) -> None:
        flat = [r.flat() for r in rows]
        if not flat:
            return
        if self.header is None:
            keys: list[str] = []
            for f in flat:
                keys += [k for k in f if k not in keys]
            self.header = keys
        with open(self.path, "a", newline="") as fh:
            w = csv.DictWriter(fh, self.header, extrasaction="ignore")
            if fh.tell() == 0:
                w.writeheader()
            w.writerows(flat)
            fh.flush()


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The table as dicts, sorted by case id."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return sorted(rows, key=lambda r: int(r["case"]))


def sort_table(path: Path) -> None:
    """Rewrite the table sorted by case id (runs may finish out of order)."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        header = list(reader.fieldnames or [])
        rows = sorted(reader, key=lambda r: int(r["case"]))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, header)
        w.writeheader()
        w.writerows(rows)


def summary_plots(path: Path, out: Path, n: int, worst: int = 10) -> list[Path]:
    """Histograms of e_max per joint and the worst cases, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_rows(path)
    ok = [r for r in rows if r["status"] == "ok"]
    files = []
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 3.2), constrained_layout=True, squeeze=False)
    for i, ax in enumerate(axes[0]):
        vals = [float(r[f"e_abs_max_{i + 1}"]) for r in ok]
        ax.hist([v for v in vals if math.isfinite(v)], bins=30)
        ax.set_xlabel(f"max |e{i + 1}| (rad)")
        ax.set_ylabel("cases")
    diverged = sum(r["status"] == "diverged" for r in rows)
    fig.suptitle(f"{len(rows)} cases: {len(ok)} ok, {diverged} diverged")
    files.append(out / "sweep_hist.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    score = [(max(float(r[f"e_abs_max_{i + 1}"]) for i in range(n)), r) for r in ok]
    score.sort(key=lambda x: -x[0] if math.isfinite(x[0]) else 0.0)
    top = score[:worst]
    fig, ax = plt.subplots(figsize=(7, 0.35 * max(len(top), 3) + 1.2), constrained_layout=True)
    ax.barh([f"case {r['case']}" for _, r in top][::-1], [s for s, _ in top][::-1])
    ax.set_xlabel("max over joints of max |e| (rad)")
    ax.set_title(f"worst {len(top)} finished cases")
    files.append(out / "sweep_worst.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files
