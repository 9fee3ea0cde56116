"""Lemma 1's data: observer gains and C̄ as numpy arrays, validated once.

Everything here is exact arithmetic on the gains; no solver is involved.

With x1 = q, x2 = q̇ − T q (eq. (17)) and the −L2 e_x1 reading of eq. (18)
(docs/choices.md, "The observer"), the error dynamics (22) have::

    A = [[T − L1, I], [−T² − L2, −T]]

and Lemma 1 (eq. (23)) asks for P = diag{P1, P2} (diagonal, positive) and σ > 0 with

    1. Q = P A + Aᵀ P + P P / σ + φ < 0,   φ = diag{0, σ C̄² I}
    2. l1_i > t_i for every joint
    3. η = k1 − R > 0,   R = [2 k1 ‖k2 p2‖ + 2 k1^γ ‖k3 p2‖ + 2 ‖χ ∘ p2‖] / Λ,  Λ = −λmax(Q)
    4. −2 P2 T + P2 P2 / σ + σ C̄² I < 0

(eq. (29) for R; ‖·‖ the Euclidean norm over joints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from symtdc.controllers.observer import ObserverGains
from symtdc.errors import ParameterError


@dataclass(frozen=True)
class LemmaData:
    """Observer gains and the Lipschitz bound C̄, as arrays (one entry per joint).

    Build it with :meth:`from_gains`, which checks the hypotheses of Lemma 1.
    """

    t: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    chi: np.ndarray
    k1: float
    k2: float
    k3: float
    gamma: float
    C: float

    @classmethod
    def from_gains(cls, gains: object, lipschitz: object) -> LemmaData:
        """Validated data from observer gains and C̄.

        Parameters
        ----------
        gains
            :class:`~symtdc.controllers.ObserverGains`, or gains that hold them as
            ``.observer`` (:class:`~symtdc.controllers.ObservedGains`).
        lipschitz
            C̄ >= 0, finite.

        Raises
        ------
        ParameterError
            If the gains are not observer gains, if k1, k2, k3 or χ is not > 0 (Lemma 1
            assumes all four positive), or if C̄ is negative or not finite.
        """
        obs = getattr(gains, "observer", gains)
        if not isinstance(obs, ObserverGains):
            raise ParameterError(
                f"gains: expected ObserverGains (or gains with .observer), got "
                f"{type(gains).__name__}"
            )
        C = check_lipschitz(lipschitz)
        for name in ("k1", "k2", "k3"):
            if not getattr(obs, name) > 0:
                raise ParameterError(
                    f"{name}: Lemma 1 assumes {name} > 0, got {getattr(obs, name)}"
                )
        t, l1, l2, chi = (np.asarray(x, dtype=float) for x in (obs.T, obs.L1, obs.L2, obs.chi))
        if np.any(chi <= 0):
            raise ParameterError(
                f"chi: Lemma 1 assumes chi positive definite (all entries > 0), got {list(obs.chi)}"
            )
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is what is looked for
            A = a_matrix(t, l1, l2)
            a_ok = bool(np.isfinite(A).all() and np.isfinite(A * A).all())
            k = np.array([obs.k1, obs.k2, obs.k3], dtype=float)
            w = k[0] * k[1] + k[0] ** float(obs.gamma) * k[2]
            w_ok = bool(np.isfinite(w * w) and np.isfinite(np.max(chi) ** 2))
        if not a_ok:
            raise ParameterError(
                f"T, L1, L2: the error dynamics A = [[T - L1, I], [-T^2 - L2, -T]] of these "
                f"gains overflow double precision (T = {list(obs.T)}, L1 = {list(obs.L1)}, "
                f"L2 = {list(obs.L2)}); Lemma 1 cannot be checked on them"
            )
        if not w_ok:
            raise ParameterError(
                f"k1, k2, k3, chi: the switching weight k1 k2 + k1^gamma k3 = {w:g} (or chi) "
                "overflows double precision in R of eq. (29); Lemma 1 cannot be checked on them"
            )
        return cls(
            t=t,
            l1=l1,
            l2=l2,
            chi=chi,
            k1=float(obs.k1),
            k2=float(obs.k2),
            k3=float(obs.k3),
            gamma=float(obs.gamma),
            C=C,
        )

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.t.size)

    @property
    def w(self) -> float:
        """Weight of ‖p2‖ in the numerator of R: k1 k2 + k1^γ k3."""
        return switching_weight(self.k1, self.k2, self.k3, self.gamma)

    def A(self) -> np.ndarray:
        """The 2n × 2n matrix A of eq. (22)."""
        return a_matrix(self.t, self.l1, self.l2)

    def numerator(self, p2: np.ndarray) -> float:
        """Numerator of eq. (29): 2 k1 ‖k2 p2‖ + 2 k1^γ ‖k3 p2‖ + 2 ‖χ ∘ p2‖, that is
        2 w ‖p2‖ + 2 ‖χ ∘ p2‖ with w = k1 k2 + k1^γ k3."""
        p2 = np.asarray(p2, dtype=float)
        return float(2.0 * self.w * np.linalg.norm(p2) + 2.0 * np.linalg.norm(self.chi * p2))

    def analytic_r_lower(self) -> float | None:
        """A lower bound on R over every certificate, or None if t_i <= C̄ for some i.

        From condition 1, Λ <= −Q_(n+i, n+i) = 2 p2_i t_i − p2_i²/σ − σ C̄² <= 2 p2_i (t_i − C̄)
        for every joint (the last step is the AM-GM inequality), so
        R >= w ‖1 / (t − C̄)‖ + ‖χ / (t − C̄)‖, whichever P and σ are used.
        """
        gap = self.t - self.C
        if np.any(gap <= 0):
            return None
        return float(self.w * np.linalg.norm(1.0 / gap) + np.linalg.norm(self.chi / gap))


def switching_weight(k1: float, k2: float, k3: float, gamma: float) -> float:
    """k1 k2 + k1^γ k3, the weight of ‖p2‖ in the numerator of R (eq. (29))."""
    return k1 * k2 + k1**gamma * k3


def a_matrix(t: np.ndarray, l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """A = [[T − L1, I], [−T² − L2, −T]] of eq. (22), for diagonals t, l1, l2."""
    t, l1, l2 = (np.asarray(x, dtype=float) for x in (t, l1, l2))
    n = t.size
    return np.block(
        [
            [np.diag(t - l1), np.eye(n)],
            [np.diag(-(t**2) - l2), np.diag(-t)],
        ]
    )


def check_lipschitz(value: object) -> float:
    """Validate C̄: one finite number >= 0."""
    try:
        C = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"lipschitz: expected a number C >= 0, got {value!r}") from None
    if not math.isfinite(C) or C < 0:
        raise ParameterError(f"lipschitz: expected a finite C >= 0, got {value!r}")
    return C
