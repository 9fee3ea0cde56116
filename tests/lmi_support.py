"""Shared helpers of the LMI tests: condition 5's M formed densely, as lmi/sampled.py's
module docstring writes it (the independent side of its normalised, joint-by-joint forms)."""

from __future__ import annotations

import numpy as np

from symtdc.lmi._data import LemmaData
from symtdc.lmi.sampling import b_matrix, step_matrix


def m_matrix(data: LemmaData, P: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """M of lmi/sampled.py's docstring (2n × 2n when C̄ = 0, else 3n × 3n)."""
    n = data.n
    Phi = step_matrix(data.A(), dt)
    X = Phi.T @ P @ Phi - P
    if data.C == 0:
        return X
    B = b_matrix(n)
    E2 = np.diag(np.r_[np.zeros(n), np.ones(n)])
    X = X + tau * data.C**2 * E2
    Y = dt * Phi.T @ P @ B
    Z = dt**2 * B.T @ P @ B - tau * np.eye(n)
    return np.block([[X, Y], [Y.T, Z]])
