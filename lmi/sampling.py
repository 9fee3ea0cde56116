"""The observer's discretisation, and the linear part of its error dynamics per sample.

The observer that runs (symtdc/controllers/observer.py) is propagated over each sample
interval h by ``substeps`` explicit Euler steps of dt = h / substeps, with q and τ held.
Per substep the error dynamics (22) become::

    e⁺ = Φ1 e + dt B ΔF + dt v̄ + d,     Φ1 = I + dt A,   B = [0; I]

(d: what the lemma's model leaves out — the plant's motion while q is held, and any F
mismatch beyond C̄). The linear part over one sample is Φ = Φ1^substeps.

Everything here is numpy on the gains; no solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symtdc import _validate as v
from symtdc import defaults
from symtdc._outputs import record
from symtdc.errors import UnknownNameError
from symtdc.options import option

#: integration rules of the observer (the one the controller implements)
RULES: tuple[str, ...] = ("euler",)


@dataclass(frozen=True)
class Sampling:
    """How the observer is discretised: sample time, rule, substeps per sample.

    Parameters
    ----------
    h
        Sample time (s), > 0; the controller's h (1 ms by default).
    substeps
        Integration steps per sample, >= 1 (``--observer-substeps``).
    rule
        ``"euler"``: explicit Euler, the rule of the observer.
    """

    h: float = option(
        defaults.H, flag="--h", type=float, help="sample time of the observer that runs (s)"
    )
    substeps: int = option(
        1, type=int, help="explicit Euler substeps per sample (the run's --observer-substeps; "
        "lmi design's default: the fewest of 1, 2, 4, 8, 16 that admit gains)",
    )  # fmt: skip
    rule: str = "euler"

    def __post_init__(self) -> None:
        object.__setattr__(self, "h", v.scalar("h", self.h, sign="positive"))
        object.__setattr__(self, "substeps", v.positive_int("substeps", self.substeps))
        if self.rule not in RULES:
            raise UnknownNameError(f"rule: unknown {self.rule!r}; expected one of {list(RULES)}")

    @property
    def dt(self) -> float:
        """Step of one substep, h / substeps (s)."""
        return self.h / self.substeps

    def label(self) -> str:
        """E.g. ``"h = 0.001 s, 1 explicit Euler substep"``."""
        s = "s" if self.substeps > 1 else ""
        return f"h = {self.h:g} s, {self.substeps} explicit Euler substep{s}"

    #: Plain-JSON view
    as_dict = record


def step_matrix(A: np.ndarray, dt: float) -> np.ndarray:
    """Φ1 = I + dt A: one explicit Euler step of ė = A e."""
    return np.eye(A.shape[0]) + dt * A


def sample_matrix(A: np.ndarray, sampling: Sampling) -> np.ndarray:
    """Φ = (I + dt A)^substeps: the linear part over one sample."""
    return np.linalg.matrix_power(step_matrix(A, sampling.dt), sampling.substeps)


def spectral_radius(M: np.ndarray) -> float:
    """max |λ| over the eigenvalues of M (numpy)."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def h_rho_max(A: np.ndarray, substeps: int) -> float:
    """Largest h with ρ((I + (h/substeps) A)^substeps) < 1 (supremum; 0 if none).

    For an eigenvalue λ of A, |1 + dt λ| < 1 iff Re λ < 0 and dt < −2 Re λ / |λ|², so the
    bound is substeps · min over the eigenvalues of −2 Re λ / |λ|².
    """
    lam = np.linalg.eigvals(A)
    if np.any(lam.real >= 0):
        return 0.0
    mag = np.abs(lam)  # -2 Re(lam) / |lam|^2 without squaring: gains up to 1e300
    return float(substeps * np.min(-2 * (lam.real / mag) / mag))


def b_matrix(n: int) -> np.ndarray:
    """B = [0; I] (2n × n): where ΔF enters."""
    return np.vstack([np.zeros((n, n)), np.eye(n)])
