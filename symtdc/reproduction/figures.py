"""Figures 2–13 of the paper, from our runs, one PNG per figure number."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from symtdc.reproduction.paper_values import CAPTIONS, FIGURES, TITLES
from symtdc.reproduction.runs import Outcome


def _mark_divergence(ax, out: Outcome) -> None:  # type: ignore[no-untyped-def]
    if out.diverged_at is not None:
        ax.text(
            0.5, 0.5, f"diverged at t = {out.diverged_at:.3f} s", transform=ax.transAxes,
            ha="center", va="center", color="tab:red", fontsize=12,
        )  # fmt: skip


def _estimates(out: Outcome) -> dict[str, np.ndarray]:
    """Observer estimates at each sample and the true values they estimate."""
    r = out.result
    T = np.array(r.settings["controller"]["gains"]["T"])
    dq_hat = r["xh2"] + T * r["xh1"]
    # ddqh entering step k is the mean rate over [t_{k-1}, t_k); so is the difference of dq
    dq = r["dq"]
    ddq_true = np.vstack(
        [np.full((1, dq.shape[1]), np.nan), np.diff(dq, axis=0) / np.diff(r.t)[:, None]]
    )
    return {"dq_hat": dq_hat, "dq": dq, "ddq_hat": r["ddqh"], "ddq": ddq_true}


def figure(number: int, out: Outcome, path: Path) -> Path:
    """Draw figure ``number`` (2–13) from the run ``out`` of its controller."""
    name, kind = FIGURES[number]
    r = out.result
    t = r.t
    title = f"Figure {number}: {CAPTIONS[kind]} ({TITLES[name]})"
    if kind == "error":
        fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
        for i in range(r.n):
            ax.plot(t, r["e"][:, i], label=f"e{i + 1}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("e = q_d − q (rad)")
        ax.legend()
        _mark_divergence(ax, out)
    else:
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, constrained_layout=True)
        est = _estimates(out) if kind in ("velocity", "acceleration") else {}
        for i, ax in enumerate(axes):
            if kind == "position":
                ax.plot(t, r["qd"][:, i], "k--", label="desired q_d")
                ax.plot(t, r["q"][:, i], label="actual q")
                ax.set_ylabel(f"q{i + 1} (rad)")
            elif kind == "torque":
                ax.plot(t, r["tau"][:, i])
                ax.set_ylabel(f"τ{i + 1} (N m)")
            elif kind == "gain":
                ax.plot(t, r["KGE"][:, i])
                ax.set_ylabel(f"K_GE{i + 1}")
            elif kind == "velocity":
                ax.plot(t, est["dq"][:, i], "k--", label=r"true $\dot q$")
                ax.plot(t, est["dq_hat"][:, i], label=r"observed $\hat x_2 + T \hat x_1$")
                ax.set_ylabel(rf"$\dot q_{i + 1}$ (rad/s)")
            elif kind == "acceleration":
                ax.plot(t, est["ddq"][:, i], "k--", label="true (mean over the sample)")
                ax.plot(t, est["ddq_hat"][:, i], label="observed")
                ax.set_ylabel(rf"$\ddot q_{i + 1}$ (rad/s²)")
            ax.set_title(f"({'ab'[i]}) joint {i + 1}", fontsize=9)
            if kind in ("position", "velocity", "acceleration"):
                ax.legend(fontsize=8)
            _mark_divergence(ax, out)
        axes[-1].set_xlabel("t (s)")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(outcomes: dict[str, Outcome], out: Path) -> list[Path]:
    """fig02.png … fig13.png."""
    return [
        figure(num, outcomes[name], out / f"fig{num:02d}.png") for num, (name, _) in FIGURES.items()
    ]
