"""The sweep's table: appended batch by batch, read back to resume, summarised in plots.

Promises (docs/sweeps.md):

* a batch is appended in one write and flushed to disk (fsync) before the next starts;
* every rewrite (sorting, dropping a torn row, widening the header) goes to a temporary
  file that replaces the table only when complete (:mod:`symtdc._outputs`);
* reading back keeps only whole rows of this table: a last line without its line end
  (a write cut by a kill), a row with the wrong number of fields, or a row whose case id,
  status or metrics do not parse is *torn*, dropped, and its case runs again.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from symtdc._outputs import atomic_open
from symtdc.errors import ParameterError
from symtdc.simulation.result import METRIC_DOCS
from symtdc.sweep.runner import Row

#: the first columns of every table
HEAD: tuple[str, ...] = ("case", "status", "diverged_at")


def metric_columns(n: int) -> list[str]:
    """The metric columns of an n-joint arm, in table order."""
    return [f"{k}_{i + 1}" for k in METRIC_DOCS for i in range(n)]


def change_columns(changes: Mapping[str, Any]) -> dict[str, Any]:
    """A case's changes as table columns (``KP`` of two joints: ``KP_1``, ``KP_2``)."""
    flat = Row(0, "", None, {}, dict(changes)).flat()
    return {k: v for k, v in flat.items() if k not in HEAD}


@dataclass
class Table:
    """What :func:`read_table` found: the header and the whole rows, by case id."""

    header: list[str] = field(default_factory=list)
    rows: dict[int, dict[str, str]] = field(default_factory=dict)
    #: torn or unreadable rows that were dropped (their cases run again)
    dropped: int = 0


def _whole(row: Mapping[str, str], metrics: Iterable[str]) -> int | None:
    """The case id of a whole row, or None for a torn or foreign one."""
    try:
        cid = int(row["case"])
        if cid < 0 or str(cid) != row["case"].strip():
            return None
        status = row["status"]
        if status not in ("ok", "diverged") and not status.startswith("invalid: "):
            return None
        if row["diverged_at"] != "":
            float(row["diverged_at"])
        for m in metrics:
            float(row[m])
    except (KeyError, ValueError, TypeError, AttributeError):
        return None
    return cid


def read_table(path: Path) -> Table:
    """Read a sweep table, keeping only its whole rows (module docstring).

    Raises
    ------
    ParameterError
        When the file is not a sweep table at all (unreadable, or another header).
    """
    if not path.exists():
        return Table()
    try:
        data = path.read_bytes().decode()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"--resume: cannot read {path} as a sweep table ({exc})") from None
    if not data.endswith("\n"):  # the last line was cut: drop it
        cut = data.rfind("\n") + 1
        torn = 1 if data[cut:].strip() else 0
        data = data[:cut]
    else:
        torn = 0
    try:
        records = list(csv.reader(io.StringIO(data, newline="")))
    except csv.Error as exc:
        raise ParameterError(f"--resume: cannot read {path} as a sweep table ({exc})") from None
    if not records:
        return Table(dropped=torn)
    header = records[0]
    if tuple(header[: len(HEAD)]) != HEAD or len(set(header)) != len(header):
        raise ParameterError(
            f"--resume: {path} is not a sweep table (its header starts {header[:3]}, "
            f"expected {list(HEAD)} and no repeated column); choose another --out"
        )
    metrics = [c for c in header if c.rpartition("_")[0] in METRIC_DOCS]
    table = Table(header, {}, torn)
    seen: dict[int, dict[str, str]] = {}
    twice: set[int] = set()
    for rec in records[1:]:
        if not rec:
            continue
        row = dict(zip(header, rec, strict=False)) if len(rec) == len(header) else {}
        cid = _whole(row, metrics) if row else None
        if cid is None:
            table.dropped += 1
        elif cid in seen:
            if seen[cid] != row:
                twice.add(cid)  # two different rows for one case: neither can be trusted
            table.dropped += 1
        else:
            seen[cid] = row
    table.rows = {cid: row for cid, row in seen.items() if cid not in twice}
    table.dropped += len(twice)
    return table


def repair(path: Path, table: Table) -> None:
    """Rewrite the table with its whole rows only (atomically), or remove a torn header."""
    if table.header:
        rewrite(path, table.header, table.rows.values())
    else:
        path.unlink(missing_ok=True)


def _text(header: Sequence[str], rows: Iterable[Mapping[str, Any]], with_header: bool) -> str:
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, header, restval="", extrasaction="raise")
    if with_header:
        w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def rewrite(path: Path, header: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    """Replace the table by ``header`` and ``rows`` sorted by case id, atomically."""
    ordered = sorted(rows, key=lambda r: int(r["case"]))
    with atomic_open(path, "w", newline="") as fh:
        fh.write(_text(header, ordered, True))


class TableWriter:
    """Appends batches of rows to the table; each batch is one write, flushed to disk.

    The header is the one of ``table`` (read back on resume), else that of the first
    batch. A batch with a column the header lacks (a case changing a name no earlier
    case changed) widens the header by an atomic rewrite of the table.
    """

    def __init__(self, path: Path, table: Table | None = None) -> None:
        self.path = path
        self.header: list[str] = list(table.header) if table else []
        self.rows: dict[int, dict[str, Any]] = dict(table.rows) if table else {}
        self._started = bool(self.header)  # the header is on disk

    def append(self, rows: Sequence[Row]) -> None:
        """Write one finished batch."""
        flat = [r.flat() for r in rows]
        if not flat:
            return
        new = [k for f in flat for k in f if k not in self.header]
        new = list(dict.fromkeys(new))
        if new and self.header:
            self.header += new
            rewrite(self.path, self.header, self.rows.values())
        elif new:
            self.header = new
        if not self._started:  # the header reaches the disk whole, or not at all
            rewrite(self.path, self.header, [])
            self._started = True
        text = _text(self.header, flat, False)
        try:
            with open(self.path, "a", newline="") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            if exc.filename is None:  # a failed write names no file: name the table
                exc.filename = str(self.path)
            raise
        for f in flat:
            self.rows[int(f["case"])] = f

    def finish(self) -> None:
        """Rewrite the table sorted by case id (batches may finish out of order)."""
        if self.header:
            rewrite(self.path, self.header, self.rows.values())


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The table's whole rows as dicts, sorted by case id."""
    return [r for _, r in sorted(read_table(path).rows.items())]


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
    _save(fig, files[-1])
    plt.close(fig)
    score = [(max(float(r[f"e_abs_max_{i + 1}"]) for i in range(n)), r) for r in ok]
    score.sort(key=lambda x: -x[0] if math.isfinite(x[0]) else 0.0)
    top = score[:worst]
    fig, ax = plt.subplots(figsize=(7, 0.35 * max(len(top), 3) + 1.2), constrained_layout=True)
    ax.barh([f"case {r['case']}" for _, r in top][::-1], [s for s, _ in top][::-1])
    ax.set_xlabel("max over joints of max |e| (rad)")
    ax.set_title(f"worst {len(top)} finished cases")
    files.append(out / "sweep_worst.png")
    _save(fig, files[-1])
    plt.close(fig)
    return files


def _save(fig: Any, path: Path) -> None:
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, dpi=110, format="png")
