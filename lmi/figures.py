"""The observer-error figure of docs/lmi.md: designed gains against the paper's.

Scenario of section 5 (eq. (48) as printed, q_d = sin 2 pi t, h = 1 ms, velocity-free
controller, F = ``paper``), with the observer started off by 0.02 rad in x̂1 and 2 rad/s
in x̂2. Run ``python -m lmi.figures docs/figures/lmi_observer_error.png``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np


def observer_error_run(
    observer: Any, time: float = 3.0, dx1: float = 0.02, dx2: float = 2.0
) -> dict[str, np.ndarray]:
    """Closed-loop run of the paper's scenario with the given observer gains.

    Returns t, e_q = x̂1 − q and e_dq = x̂2 + T x̂1 − q̇ (arrays N, and N × 2).
    """
    from symtdc.controllers import ObserverOptions, build_controller, default_gains
    from symtdc.models import build_model
    from symtdc.simulation import SimSettings, simulate

    g = default_gains("velocity-free", 2).replace(**observer.values())
    ctrl = build_controller("velocity-free", gains=g, observer=ObserverOptions(F="paper"))
    lay = ctrl.z_layout
    T = np.asarray(observer.T)
    vals = {f.name: np.zeros(f.size) for f in lay.fields}
    vals.update(xh1=np.full(2, dx1), xh2=np.full(2, dx2), primed=np.ones(1))  # q(0) = 0
    res = simulate(ctrl, build_model("printed"), settings=SimSettings(time=time),
                   z0=lay.pack(vals))  # fmt: skip
    return {
        "t": res.t,
        "e_q": res["xh1"] - res["q"],
        "e_dq": res["xh2"] + T * res["xh1"] - res["dq"],
    }


def observer_error_figure(path: str | Path, time: float = 3.0) -> Path:
    """Design gains (T = 10 I, eta_min = 0.01), run both, and write the figure."""
    import matplotlib.pyplot as plt

    from symtdc.controllers import ObserverGains
    from symtdc.lmi.design import DesignSpec, design_gains

    paper = ObserverGains.paper()
    des = design_gains(
        paper, DesignSpec(eta_min=0.01, h=None), T=(10.0, 10.0)
    )  # §10: four conditions
    if des.gains is None:  # pragma: no cover - the design is feasible (tests)
        raise RuntimeError(des.reason)
    runs = {
        "designed (Lemma 1 holds)": observer_error_run(des.gains, time),
        "paper's gains (condition 3 fails)": observer_error_run(paper, time),
    }
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    styles = {0: "-", 1: "--"}
    colors = dict(zip(runs, ("tab:blue", "tab:red"), strict=True))
    for label, r in runs.items():
        for j in range(2):
            kw = {"color": colors[label], "ls": styles[j], "lw": 1.0}
            axes[0].semilogy(r["t"], np.abs(r["e_dq"][:, j]), label=f"{label}, joint {j + 1}", **kw)
            axes[1].semilogy(r["t"], np.abs(r["e_q"][:, j]), **kw)
    axes[0].set_ylabel("|velocity estimate error| (rad/s)")
    axes[1].set_ylabel("|x1_hat - q| (rad)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8, loc="lower left")
    axes[0].set_title(
        "Observer (18), F = paper, paper's scenario; start 0.02 rad / 2 rad/s off", fontsize=10
    )
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":  # pragma: no cover
    print(observer_error_figure(sys.argv[1] if len(sys.argv) > 1 else "lmi_observer_error.png"))
