"""Certificates (P, σ) of Lemma 1 and their re-verification in numpy.

A solver's status is never the verdict. Every certificate is checked here from its numbers
alone, with numpy and the tolerances below:

- P > 0: every diagonal entry > 0 and cond(P) <= :data:`P_COND_MAX`.
- Q < 0: λmax(Q) < −:data:`EIG_RTOL` · scale(Q), where scale(Q) = 2 ‖P A‖ + ‖P‖² / σ + σ C̄²
  bounds the size of every term of Q, so rounding in forming Q cannot flip the sign.
- Condition 4, per joint: −2 p2_i t_i + p2_i²/σ + σ C̄² < −EIG_RTOL · (2 p2_i t_i + p2_i²/σ + σ C̄²).
- Condition 3: η = k1 − R > :data:`ETA_RTOL` · max(k1, R), with R recomputed from eq. (29)
  and Λ = −λmax(Q) from numpy's eigenvalues.
- Claims: what the solver claimed (Λ, R) must be delivered within :data:`CLAIM_RTOL`;
  a certificate that claims more than its numbers give is reported as inconsistent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from symtdc import _validate as v
from symtdc._outputs import json_name, record
from symtdc.errors import DimensionError, ParameterError
from symtdc.lmi._data import LemmaData

#: relative tolerance of the eigenvalue tests (Q < 0, condition 4)
EIG_RTOL = 1e-9
#: largest accepted condition number of P
P_COND_MAX = 1e12
#: relative tolerance of η > 0
ETA_RTOL = 1e-9
#: relative tolerance between what a certificate claims and what numpy recomputes
CLAIM_RTOL = 1e-6

TOLERANCES: dict[str, float] = {
    "eig_rtol": EIG_RTOL,
    "p_cond_max": P_COND_MAX,
    "eta_rtol": ETA_RTOL,
    "claim_rtol": CLAIM_RTOL,
}


@dataclass(frozen=True)
class Certificate:
    """A candidate (P, σ) for Lemma 1, with what its producer claims about it.

    Parameters
    ----------
    p1, p2
        Diagonals of P1 and P2.
    sigma
        σ > 0 of eq. (23).
    claimed_Lambda
        Claimed Λ = −λmax(Q) (``None``: no claim).
    claimed_R
        Claimed R of eq. (29) (``None``: no claim).
    source
        Who produced it (for reports), e.g. ``"CLARABEL: min R"``.
    """

    p1: tuple[float, ...] = json_name("P1")
    p2: tuple[float, ...] = json_name("P2")
    sigma: float
    claimed_Lambda: float | None = None
    claimed_R: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        p1 = v.vector("P1", self.p1)
        p2 = v.vector("P2", self.p2, n=len(p1))
        object.__setattr__(self, "p1", p1)
        object.__setattr__(self, "p2", p2)
        sigma = float(self.sigma)
        if not (math.isfinite(sigma) and sigma > 0):
            raise ParameterError(f"sigma: expected a finite number > 0, got {self.sigma!r}")
        object.__setattr__(self, "sigma", sigma)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.p1)

    def P(self) -> np.ndarray:
        """P = diag{P1, P2}, 2n × 2n."""
        return np.diag(np.r_[self.p1, self.p2])

    #: Plain-JSON view
    as_dict = record

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Certificate:
        """Inverse of :meth:`as_dict` (missing claims are no claims)."""
        try:
            return cls(
                p1=tuple(d["P1"]),
                p2=tuple(d["P2"]),
                sigma=d["sigma"],
                claimed_Lambda=d.get("claimed_Lambda"),
                claimed_R=d.get("claimed_R"),
                source=str(d.get("source", "")),
            )
        except KeyError as exc:
            raise ParameterError(f"certificate: missing key {exc.args[0]!r}") from None


@dataclass(frozen=True)
class Verification:
    """What numpy finds about one certificate for given gains and C̄.

    Attributes
    ----------
    p_ok
        P > 0 with cond(P) <= P_COND_MAX.
    lambda_max_Q, Q_scale
        λmax(Q) and the scale the Q < 0 test is relative to.
    Lambda
        −λmax(Q).
    decay_rate
        −λmax(P^(−1/2) Q P^(−1/2)): the rate α of V̇1 <= −α V1 for V1 = e_xᵀ P e_x,
        switching terms aside (1/s).
    R, eta
        R of eq. (29) and η = k1 − R (``None`` when Λ <= 0).
    cond4, cond4_margin
        −2 p2_i t_i + p2_i²/σ + σ C̄² per joint, and min_i of its negative over p2_i (1/s).
    holds
        Verdict per condition ``"1"`` ... ``"4"`` from these numbers and the tolerances.
    mismatches
        Claims of the certificate that its numbers do not deliver.
    """

    p_ok: bool = json_name("P_positive")
    p_cond: float = json_name("P_condition_number")
    lambda_max_Q: float
    Q_scale: float
    Lambda: float
    decay_rate: float
    R: float | None
    eta: float | None
    cond2_gap: tuple[float, ...] = json_name("l1_minus_t")
    cond4: tuple[float, ...] = json_name("condition4_per_joint")
    cond4_margin: float = json_name("condition4_margin")
    holds: dict[str, bool] = field(default_factory=dict)
    mismatches: tuple[str, ...] = ()

    @property
    def consistent(self) -> bool:
        """True when the certificate delivers everything it claims."""
        return not self.mismatches

    #: Plain-JSON view
    as_dict = record


def verify(data: LemmaData, cert: Certificate) -> Verification:
    """Re-verify ``cert`` in numpy (module docstring for the tolerances).

    Raises
    ------
    DimensionError
        If the certificate is for another number of joints.
    """
    if cert.n != data.n:
        raise DimensionError(f"certificate: it is for {cert.n} joints, the gains for {data.n}")
    p = np.r_[cert.p1, cert.p2]
    p_cond = float(p.max() / p.min()) if p.min() > 0 else math.inf
    p_ok = bool(p.min() > 0 and p_cond <= P_COND_MAX)
    P, A, sigma, C = cert.P(), data.A(), cert.sigma, data.C
    phi = np.diag(np.r_[np.zeros(data.n), np.full(data.n, sigma * C**2)])
    Q = P @ A + A.T @ P + P @ P / sigma + phi  # formed densely, then symmetrised
    Q = 0.5 * (Q + Q.T)
    lam = float(np.linalg.eigvalsh(Q).max())
    scale = float(2 * np.linalg.norm(P @ A, 2) + np.linalg.norm(P, 2) ** 2 / sigma + sigma * C**2)
    Lambda = -lam
    if p.min() > 0:
        d = 1.0 / np.sqrt(p)
        decay = float(-np.linalg.eigvalsh(d[:, None] * Q * d[None, :]).max())
    else:
        decay = -math.inf
    cond1 = p_ok and lam < -EIG_RTOL * scale
    p2 = np.asarray(cert.p2)
    c4 = -2 * p2 * data.t + p2**2 / sigma + sigma * C**2
    s4 = 2 * p2 * data.t + p2**2 / sigma + sigma * C**2
    cond4 = p_ok and bool(np.all(c4 < -EIG_RTOL * s4))
    c4_margin = float(np.min(-c4 / p2)) if p2.min() > 0 else -math.inf
    gap = data.l1 - data.t
    R = eta = None
    cond3 = False
    if Lambda > 0:
        R = data.numerator(p2) / Lambda
        eta = data.k1 - R
        cond3 = cond1 and eta > ETA_RTOL * max(data.k1, R)
    mism: list[str] = []
    if cert.claimed_Lambda is not None and Lambda < cert.claimed_Lambda * (1 - CLAIM_RTOL):
        mism.append(
            f"claimed Lambda = {cert.claimed_Lambda:.6g}, numpy gives -lambda_max(Q) = {Lambda:.6g}"
        )
    if cert.claimed_R is not None and (R is None or R > cert.claimed_R * (1 + CLAIM_RTOL)):
        got = "no R (Q is not negative definite)" if R is None else f"R = {R:.6g}"
        mism.append(f"claimed R = {cert.claimed_R:.6g}, numpy gives {got}")
    return Verification(
        p_ok=p_ok,
        p_cond=p_cond,
        lambda_max_Q=lam,
        Q_scale=scale,
        Lambda=Lambda,
        decay_rate=decay,
        R=R,
        eta=eta,
        cond2_gap=tuple(float(x) for x in gap),
        cond4=tuple(float(x) for x in c4),
        cond4_margin=c4_margin,
        holds={"1": cond1, "2": bool(np.all(gap > 0)), "3": cond3, "4": cond4},
        mismatches=tuple(mism),
    )


def verify_certificate(gains: object, lipschitz: float, cert: Certificate) -> Verification:
    """Re-verify a certificate for observer gains and C̄, in numpy only.

    Parameters
    ----------
    gains
        :class:`~symtdc.controllers.ObserverGains` (or gains with ``.observer``).
    lipschitz
        C̄ >= 0.
    cert
        The certificate, e.g. ``Certificate.from_dict(report["certificate"])``.

    Returns
    -------
    Verification
        Per-condition verdicts and the recomputed Λ, R, η, decay rate.
    """
    return verify(LemmaData.from_gains(gains, lipschitz), cert)
