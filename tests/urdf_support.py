"""Shared helpers of the URDF tests: Pinocchio's numbers at our coordinates."""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"
ARM4 = DATA / "arm4.urdf"
PAPER_2LINK = DATA / "paper_2link.urdf"


def pin_q(pm, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration for our joint coordinates (continuous joints: cos, sin)."""
    parts = []
    for i, x in enumerate(q):
        parts.append([np.cos(x), np.sin(x)] if pm.joints[i + 1].nq == 2 else [x])
    return np.concatenate(parts)


def rel_err(ours, ref) -> float:
    """max |ours - ref| / max |ref| (the issue's agreement measure)."""
    ref = np.asarray(ref, dtype=float)
    ours = np.asarray(ours, dtype=float).reshape(ref.shape)
    return float(np.abs(ours - ref).max() / max(np.abs(ref).max(), 1e-300))


def pin_terms(pin, pm, q, dq, ddq, tau) -> dict[str, np.ndarray]:
    """rnea, crba (symmetrised), aba, gravity and nonlinear effects from Pinocchio."""
    pd = pm.createData()
    qp = pin_q(pm, q)
    M = pin.crba(pm, pd, qp).copy()
    return {
        "id": pin.rnea(pm, pd, qp, dq, ddq).copy(),
        "M": np.triu(M) + np.triu(M, 1).T,
        "G": pin.computeGeneralizedGravity(pm, pd, qp).copy(),
        "fd": pin.aba(pm, pd, qp, dq, tau).copy(),
        "bias": pin.nonLinearEffects(pm, pd, qp, dq).copy(),
    }


def our_terms(model, q, dq, ddq, tau, theta) -> dict[str, np.ndarray]:
    """The same terms from a symtdc model."""
    return {
        "id": np.asarray(model.id(q, dq, ddq, theta)).ravel(),
        "M": np.asarray(model.M(q, theta)),
        "G": np.asarray(model.G(q, theta)).ravel(),
        "fd": np.asarray(model.fd(q, dq, tau, theta)).ravel(),
        "bias": np.asarray(model.bias(q, dq, theta)).ravel(),
    }


def frictionless(model) -> np.ndarray:
    """The model's default theta with friction set to zero (Pinocchio has none)."""
    th = model.theta_default.copy()
    lay = model.theta_layout
    th[lay.slice("Fc")] = 0.0
    th[lay.slice("Fv")] = 0.0
    return th
