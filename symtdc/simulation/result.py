"""The result of a closed-loop run: signals by name, metrics, plot, CSV and JSON."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symtdc._outputs import atomic_open, plain, write_atomic
from symtdc.simulation.metrics import METRIC_DOCS, MetricAccumulator, compute_metrics

__all__ = ["METRIC_DOCS", "MetricAccumulator", "SimulationResult", "compute_metrics"]


def finite_or_null(obj: Any) -> Any:
    """Replace NaN and infinities by None, so the JSON is valid JSON (:func:`plain`)."""
    return plain(obj, finite=True)


@dataclass(frozen=True)
class SimulationResult:
    """Samples t_k, k = 0 .. N-1, and everything measured at them.

    Attributes
    ----------
    t
        Sample times (s), shape (N,).
    signals
        ``q``, ``dq``, ``tau``, ``qd``, ``e`` (= qd - q) and ``q_meas``, each (N, n).
    z
        Controller memory entering each step, by z field name, each (N, size).
    z_entries
        Flat entry names of z (``tau_hist_1`` ...), the CSV column names.
    metrics
        Per-joint metrics, see :data:`METRIC_DOCS`.
    settings
        Everything that produced the run (controller, gains, model, parameters, ...).
    diverged_at
        Time of the first bad sample when the run diverged, else None.
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    z: dict[str, np.ndarray]
    z_entries: list[str]
    metrics: dict[str, list[float]]
    settings: dict[str, Any]
    diverged_at: float | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.signals["q"].shape[1])

    def __getitem__(self, name: str) -> np.ndarray:
        """A signal (``"q"``), a z field (``"tau_hist"``) or one z entry (``"tau_hist_2"``).

        Signals and fields are (N, width) arrays; a single entry is an (N,) array.
        """
        if name in self.signals:
            return self.signals[name]
        if name in self.z:
            return self.z[name]
        entry = name.removeprefix("z.")
        if entry in self.z_entries:
            k = self.z_entries.index(entry)
            return np.hstack(list(self.z.values()))[:, k]
        raise KeyError(
            f"no signal {name!r}; have {sorted(self.signals)}, z fields {sorted(self.z)} "
            f"and z entries {self.z_entries}"
        )

    def columns(self) -> tuple[list[str], np.ndarray]:
        """CSV header and the (N, columns) data matrix."""
        names = ["t"]
        blocks = [self.t[:, None]]
        for key in ("q", "dq", "tau", "qd", "e", "q_meas"):
            names += [f"{key}_{i + 1}" for i in range(self.n)]
            blocks.append(self.signals[key])
        names += [f"z.{nm}" for nm in self.z_entries]
        blocks += [self.z[k] for k in self.z]
        return names, np.hstack(blocks) if blocks else np.zeros((0, 0))

    def to_csv(self, path: str | Path) -> Path:
        """Write every signal and z entry, one row per sample."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        names, data = self.columns()
        with atomic_open(path, "w", newline="") as fh:  # whole, or not at all
            w = csv.writer(fh)
            w.writerow(names)
            for row in data:
                w.writerow([repr(float(x)) for x in row])
        return path

    def summary(self) -> dict[str, Any]:
        """Plain-JSON summary: metrics, divergence and settings (no trajectory)."""
        return {
            "metrics": self.metrics,
            "metric_definitions": METRIC_DOCS,
            "diverged": self.diverged_at is not None,
            "diverged_at": self.diverged_at,
            "samples": int(self.t.size),
            "settings": self.settings,
        }

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`summary` as JSON."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(finite_or_null(self.summary()), indent=2, allow_nan=False) + "\n"
        return write_atomic(path, text)

    def plot(self, path: str | Path | None = None, title: str | None = None) -> Any:
        """Position tracking, tracking error and torque against time.

        Returns the matplotlib Figure; writes a PNG when ``path`` is given.
        """
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        for i in range(self.n):
            line = axes[0].plot(self.t, self.signals["q"][:, i], label=f"q{i + 1}")[0]
            axes[0].plot(
                self.t,
                self.signals["qd"][:, i],
                "--",
                color=line.get_color(),
                label=f"q{i + 1} desired",
            )
            axes[1].plot(self.t, self.signals["e"][:, i], label=f"e{i + 1}")
            axes[2].plot(self.t, self.signals["tau"][:, i], label=f"tau{i + 1}")
        for ax, lab in zip(
            axes, ("position (rad)", "error e = qd - q (rad)", "torque (N m)"), strict=True
        ):
            ax.set_ylabel(lab)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize="small", ncol=min(self.n, 4))
        axes[-1].set_xlabel("t (s)")
        ctrl = self.settings.get("controller", {}).get("name", "?")
        model = self.settings.get("model", {}).get("name", "?")
        head = title or f"{ctrl} on model '{model}'"
        if self.diverged_at is not None:
            head += f" (diverged at t = {self.diverged_at:.4g} s)"
        fig.suptitle(head)
        fig.tight_layout()
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_open(path, "wb") as fh:
                fig.savefig(fh, dpi=120, format=Path(path).suffix.lstrip(".").lower() or "png")
            plt.close(fig)
        return fig
