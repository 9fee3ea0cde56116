"""The sampled-data condition (condition 5): a discrete Lyapunov certificate per substep.

For the observer as it runs (lmi/sampling.py), one substep of the error is
e⁺ = Φ1 e + dt B ΔF + dt v̄ + d, with ‖ΔF‖ <= C̄ ‖e_x2‖. Condition 5 asks for a diagonal
P = diag{P1, P2} > 0 and τ >= 0 (τ only when C̄ > 0) with, for every e and every ΔF with
‖ΔF‖ <= C̄ ‖e_x2‖ (S-procedure, lossless for one quadratic constraint),

    M = [[Φ1ᵀ P Φ1 − P + τ C̄² E2,   dt Φ1ᵀ P B],
         [dt Bᵀ P Φ1,                dt² Bᵀ P B − τ I]]  < 0              (E2 = diag{0, I})

so that V(e) = eᵀ P e shrinks over every substep of the linear part, ΔF included:
V(Φ1 e + dt B ΔF) <= κ V(e) with κ < 1 computed from M (below). Everything is diagonal, so
after ordering the states joint by joint M splits into one 3 × 3 block per joint (2 × 2 for
C̄ = 0) sharing τ.

Which P. The verdict tries the certificate of conditions 1–4 first (same V1, τ = dt σ);
when it does not contract at this dt, a second certificate is solved for (max λ with
−M ⪰ dt λ diag{I, 0}, tr P = 1). That program is posed per substep (Schur form with
P Φ1, :func:`joint_sampled_blocks`) and, when that solve fails or gives nothing that
verifies, per second: −M / dt = −(M1 + σ' N) − dt [A B]ᵀ P [A B] ⪰ λ diag{I, 0}
(:func:`joint_rate_blocks`), the same condition with entries of the order of P A rather
than a difference of O(1) terms of size O(dt); each with the requested solver, then
with a second one (:func:`symtdc.lmi.solvers.fallback_solvers`). Only when no attempt
gives a certificate that verifies and none proves max λ <= 0 (an accurate optimum of
the per-second form) is condition 5 undecided. Either way the numbers below come from
numpy only:

- S = X − Y Z⁻¹ Yᵀ for M = [[X, Y], [Yᵀ, Z]] (Z < 0), so V(Φ1 e + dt B ΔF) − V(e) <= eᵀ S e
  for every admissible ΔF; κ = 1 − λmin(−P^−½ S P^−½), λ_d = λmin(−S).
- M < 0: λmax(D M D) < −EIG_RTOL · scale with D = diag{P^−½, s I} (a congruence: same
  definiteness), formed directly from Φ̃ = P^½ Φ1 P^−½ (:func:`normalised_m`) so that
  the test does not depend on how P is scaled joint by joint (a certificate with p2 ≪ p1
  is as good as one with p2 = p1): its e block is Φ̃ᵀ Φ̃ − I + τ C̄² P^−1 E2, its ΔF
  block dt² P2 / τ − I (s² = 1/τ), and scale = ‖Φ̃‖² + 1 + τ C̄² max 1/p2 +
  (dt² max p2 + τ) / τ. Its Schur complement is P^−½ S P^−½, whose smallest eigenvalue
  gives κ.
- The largest h of the certificate (P and σ' = τ/dt fixed): M = dt (M1 + σ' N + dt M2) with
  M1 = [[P A + Aᵀ P, P B], [Bᵀ P, 0]], N = diag{C̄² E2, −I}, M2 = [A B]ᵀ P [A B] ⪰ 0, so
  M < 0 iff dt < 1 / λmax((−(M1 + σ' N))^−½ M2 (−(M1 + σ' N))^−½), an interval in h.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np

from symtdc._outputs import json_name, plain, record
from symtdc.lmi._data import LemmaData
from symtdc.lmi.certificate import EIG_RTOL, P_COND_MAX, Certificate
from symtdc.lmi.errors import SolverError
from symtdc.lmi.programs import LemmaProgram, affine
from symtdc.lmi.report import Condition, _fmt
from symtdc.lmi.sampling import (
    Sampling,
    b_matrix,
    h_rho_max,
    sample_matrix,
    spectral_radius,
    step_matrix,
)
from symtdc.lmi.solvers import SolveInfo, failed_info, fallback_solvers, solve


@dataclass(frozen=True)
class SampledCertificate:
    """(P, σ') of condition 5: diagonals of P1, P2 and σ' = τ / dt (0 when C̄ = 0)."""

    p1: tuple[float, ...] = json_name("P1")
    p2: tuple[float, ...] = json_name("P2")
    sigma: float
    source: str

    #: Plain-JSON view
    as_dict = record


@dataclass(frozen=True)
class SampledVerification:
    """What numpy finds about a certificate of condition 5 at one sampling.

    Attributes
    ----------
    holds
        M < 0 within tolerance and P > 0.
    lambda_max_M, M_scale
        λmax(D M D) (module docstring) and the scale of the test.
    kappa, kappa_sample
        V(Φ1 e + dt B ΔF) <= κ V(e) per substep; κ^substeps per sample.
    lambda_d
        V(Φ1 e + dt B ΔF) − V(e) <= −λ_d ‖e‖² per substep.
    decay_rate
        −ln κ / dt (1/s): the rate of V per second of the sampled linear part.
    h_max
        Largest h (same substeps) for which this certificate holds.
    """

    holds: bool
    lambda_max_M: float
    M_scale: float
    kappa: float
    kappa_sample: float
    lambda_d: float
    decay_rate: float
    h_max: float

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view (NaN and infinities as None)."""
        return plain(record(self), finite=True)


def h_max_of(data: LemmaData, P: np.ndarray, sigma: float, substeps: int) -> float:
    """Largest h for which (P, σ' = sigma) satisfies M < 0 (0 if M1 + σ' N is not < 0)."""
    n, A = data.n, data.A()
    if data.C == 0:
        M1, M2 = P @ A + A.T @ P, A.T @ P @ A
    else:
        B = b_matrix(n)
        AB = np.hstack([A, B])
        M1 = np.block([[P @ A + A.T @ P, P @ B], [B.T @ P, np.zeros((n, n))]])
        N = np.diag(np.r_[np.zeros(n), np.full(n, data.C**2), -np.ones(n)])
        M1 = M1 + sigma * N
        M2 = AB.T @ P @ AB
    M1 = -0.5 * (M1 + M1.T)
    lam, V = np.linalg.eigh(M1)
    if lam.min() <= 0:
        return 0.0
    W = V / np.sqrt(lam)  # W^T M1 W = I
    top = float(np.linalg.eigvalsh(W.T @ M2 @ W).max())
    return math.inf if top <= 0 else substeps / top


def normalised_m(
    data: LemmaData, p: np.ndarray, tau: float, dt: float
) -> tuple[np.ndarray, float, np.ndarray | None]:
    """D M D for D = diag{P^−½, s I} (module docstring), formed from Φ̃ = P^½ Φ1 P^−½ so
    that its rounding is relative to its own entries; the scale of its test; and its
    Schur complement S̃ = P^−½ S P^−½ (None when its ΔF block is not negative definite).
    """
    n, n2 = data.n, 2 * data.n
    sq = np.sqrt(p)
    Phi = step_matrix(data.A(), dt)
    Pt = sq[:, None] * Phi / sq[None, :]
    X = Pt.T @ Pt - np.eye(n2)
    if data.C == 0:
        X = 0.5 * (X + X.T)
        return X, float(np.linalg.norm(Pt, 2) ** 2 + 1), X
    p2 = p[n:]
    e2 = np.r_[np.zeros(n), tau * data.C**2 / p2]
    X = X + np.diag(e2)
    s2 = 1 / tau if tau > 0 else 1 / (dt**2 * p2.max())  # s²: ΔF block of order 1
    Y = math.sqrt(s2) * dt * Pt.T @ np.vstack([np.zeros((n, n)), np.diag(np.sqrt(p2))])
    Z = s2 * np.diag(dt**2 * p2 - tau)
    M = np.block([[X, Y], [Y.T, Z]])
    M = 0.5 * (M + M.T)
    scale = float(np.linalg.norm(Pt, 2) ** 2 + 1 + e2.max() + s2 * (dt**2 * p2.max() + tau))
    if np.diag(Z).max() >= 0:
        return M, scale, None
    S = X - Y @ np.linalg.solve(Z, Y.T)
    return M, scale, 0.5 * (S + S.T)


def verify_sampled(
    data: LemmaData, sampling: Sampling, p1: Sequence[float], p2: Sequence[float], sigma: float
) -> SampledVerification:
    """Re-verify a certificate of condition 5 in numpy (module docstring)."""
    dt = sampling.dt
    p = np.r_[p1, p2]
    tau = dt * sigma
    p_ok = bool(p.min() > 0 and p.max() / p.min() <= P_COND_MAX)
    lam, scale, kappa, lam_d = math.inf, math.inf, math.inf, math.inf
    if p_ok:
        Mt, scale, St = normalised_m(data, p, tau, dt)
        lam = float(np.linalg.eigvalsh(Mt).max())
        if St is not None:
            kappa = float(1 - np.linalg.eigvalsh(-St).min())
            sq = np.sqrt(p)
            lam_d = float(np.linalg.eigvalsh(-(sq[:, None] * St * sq[None, :])).min())
    holds = p_ok and lam < -EIG_RTOL * scale and kappa < 1
    rate = -math.log(kappa) / dt if 0 < kappa < 1 else (math.inf if kappa <= 0 else -math.inf)
    return SampledVerification(
        holds=holds,
        lambda_max_M=lam,
        M_scale=scale,
        kappa=kappa,
        kappa_sample=kappa**sampling.substeps if math.isfinite(kappa) else math.inf,
        lambda_d=lam_d,
        decay_rate=rate,
        h_max=h_max_of(data, np.diag(p), sigma, sampling.substeps) if p_ok else 0.0,
    )


# -- convex programs (cvxpy) ------------------------------------------------------------
def joint_sampled_blocks(
    t: float,
    C: float,
    dt: float,
    rate: float,
    *,
    l1: float | None = None,
    l2: float | None = None,
) -> dict[str, np.ndarray]:
    """Coefficient matrices F_k of one joint's condition 5, Σ_k x_k F_k ⪰ 0, in Schur form::

        [[(1 − dt rate) P − dt lam I − τ C̄² E2,  0,  Gᵀ],
         [0,                                      τ,  dt (P b)ᵀ],
         [G,                                      dt P b,  P]]  ⪰ 0

    with G = P Φ1 = P + dt [[t p1 − y1, p1], [−t² p2 − y2, −t p2]] and rows (e1, e2, f, ·, ·);
    the f row and column only when C̄ > 0, scaled by 1/dt (a congruence), so that the
    variable is ν = τ / dt² (of the order of P). It says
    V(Φ1 e + dt b f) <= (1 − dt rate) V(e) − dt lam ‖e‖² + τ (f² − C̄² e2²). Keys: p1, p2,
    y1, y2 (design, when ``l1`` is None; else y = l p is folded into p), nu, lam.
    """
    f = C > 0
    m = 5 if f else 4
    g1, g2 = (3, 4) if f else (2, 3)
    k = 1 - dt * rate
    design = l1 is None
    F = {key: np.zeros((m, m)) for key in ("p1", "p2", "lam")}

    def put(key: str, i: int, j: int, val: float) -> None:
        F.setdefault(key, np.zeros((m, m)))
        F[key][i, j] += val
        if i != j:
            F[key][j, i] += val

    put("p1", 0, 0, k)
    put("p2", 1, 1, k)
    put("lam", 0, 0, -dt)
    put("lam", 1, 1, -dt)
    put("p1", 0, g1, 1 + dt * t if design else 1 + dt * (t - l1))  # type: ignore[operator]
    put("p1", 1, g1, dt)
    put("p2", 0, g2, -dt * t * t if design else -dt * (t * t + l2))  # type: ignore[operator]
    put("p2", 1, g2, 1 - dt * t)
    put("p1", g1, g1, 1.0)
    put("p2", g2, g2, 1.0)
    if design:
        put("y1", 0, g1, -dt)
        put("y2", 0, g2, -dt)
    if f:
        put("nu", 1, 1, -(dt**2) * C**2)
        put("nu", 2, 2, 1.0)
        put("p2", 2, g2, 1.0)
    return F


def sampled_constraints(
    prog: LemmaProgram, sampling: Sampling, rate: float, lam: cp.Expression | None = None
) -> tuple[list[cp.Constraint], cp.Variable | None]:
    """Condition 5 for every joint on the variables of a LemmaProgram (check or design),
    with the term in ``lam`` when one is given.

    Returns the constraints and ν = τ / dt² (``None`` when C̄ = 0).
    """
    nu = cp.Variable(nonneg=True, name="nu") if prog.C > 0 else None
    out = []
    for i in range(prog.n):
        F = joint_sampled_blocks(
            prog.t[i], prog.C, sampling.dt, rate,
            l1=None if prog.design else prog.l1[i], l2=None if prog.design else prog.l2[i],
        )  # fmt: skip
        out.append(affine(F, {**prog.x(i), "nu": nu, "lam": lam}) >> 0)
    return out, nu


def joint_rate_blocks(t: float, C: float, dt: float, l1: float, l2: float) -> dict[str, np.ndarray]:
    """Coefficient matrices F_k of one joint's condition 5 per second, Σ_k x_k F_k ⪰ 0::

        [[−(M1 + σ' N) − λ diag{1, 1, 0},  √dt (P [A b])ᵀ],
         [√dt P [A b],                       P]]  ⪰ 0

    with M1 = [[P A + Aᵀ P, P b], [bᵀ P, 0]], N = diag{0, C̄², −1}, A = [[t − l1, 1],
    [−t² − l2, −t]] and b = (0, 1): by a Schur complement, −M / dt ⪰ λ diag{1, 1, 0} for M
    of the module docstring, i.e. the substep condition divided by dt. Without C̄ the f
    row and column are dropped (M1 = P A + Aᵀ P). Keys: p1, p2, sigma (σ' = τ / dt), lam.
    """
    f = C > 0
    A = np.array([[t - l1, 1.0], [-t * t - l2, -t]])
    b = np.array([[0.0], [1.0]])
    AB = np.hstack([A, b]) if f else A
    k = AB.shape[1]
    r = math.sqrt(dt)
    F: dict[str, np.ndarray] = {}
    for key, P in (("p1", np.diag([1.0, 0.0])), ("p2", np.diag([0.0, 1.0]))):
        M1 = P @ A + A.T @ P
        if f:
            M1 = np.block([[M1, P @ b], [b.T @ P, np.zeros((1, 1))]])
        F[key] = np.block([[-M1, r * (P @ AB).T], [r * (P @ AB), P]])
    zeros = np.zeros((k + 2, k + 2))
    F["lam"] = zeros.copy()
    F["lam"][:2, :2] = -np.eye(2)
    if f:
        F["sigma"] = zeros.copy()
        F["sigma"][:k, :k] = -np.diag([0.0, C * C, -1.0])
    return F


#: the forms of condition 5's max-margin program, in the order they are tried
FORMS5: tuple[str, ...] = ("substep", "per second")


def _max_margin(
    data: LemmaData, sampling: Sampling, solver: str, form: str
) -> tuple[SampledCertificate | None, SolveInfo, float | None]:
    """max λ of condition 5 in ``form`` (tr P = 1): the certificate if λ > 0, the solve,
    and λ (None when the solver returned no value)."""
    prog = LemmaProgram(data.t, data.C, l1=data.l1, l2=data.l2)
    lam = cp.Variable(name="lambda")
    sig: cp.Variable | None = None
    if form == "substep":
        cons, nu = sampled_constraints(prog, sampling, 0.0, lam)
    else:
        nu = None
        sig = cp.Variable(nonneg=True, name="sigma") if data.C > 0 else None
        cons = []
        for i in range(data.n):
            F = joint_rate_blocks(data.t[i], data.C, sampling.dt, data.l1[i], data.l2[i])
            cons.append(affine(F, {**prog.x(i), "sigma": sig, "lam": lam}) >> 0)
    cons.append(cp.sum(prog.p1) + cp.sum(prog.p2) == 1)
    problem = cp.Problem(cp.Maximize(lam), cons)
    info = solve(problem, solver, f"sampled-data: max margin ({form})")
    if info.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or lam.value is None:
        return None, info, None
    value = float(lam.value)
    if value <= 0 or prog.p1.value is None or prog.p2.value is None:
        return None, info, value
    if nu is not None:
        sigma = float(nu.value) * sampling.dt  # tau/dt = nu dt
    else:
        sigma = float(sig.value) if sig is not None else 0.0
    cert = SampledCertificate(
        tuple(float(x) for x in prog.p1.value), tuple(float(x) for x in prog.p2.value),
        sigma, f"{info.solver}: own certificate (max margin {form}, tr P = 1)",
    )  # fmt: skip
    return cert, info, value


@dataclass(frozen=True)
class OwnSearch:
    """The search for a certificate of condition 5 of its own.

    Attributes
    ----------
    certificate, verification
        The first certificate found that verifies in numpy, or None.
    solves
        Every attempt, in order (form and solver in ``SolveInfo.what`` and ``.solver``).
    refuted
        An accurate optimum of the per-second form has max λ <= 0: no diagonal P (and τ)
        makes M < 0.
    tried
        One line per attempt, for the report.
    """

    certificate: SampledCertificate | None
    verification: SampledVerification | None
    solves: tuple[SolveInfo, ...]
    refuted: bool
    tried: tuple[str, ...]


def own_certificate(
    data: LemmaData, sampling: Sampling, solver: str, *, retry: bool = True
) -> OwnSearch:
    """A certificate of condition 5 of its own: max λ with −M ⪰ dt λ diag{I, 0}, tr P = 1,
    in each form of :data:`FORMS5` with each solver of
    :func:`~symtdc.lmi.solvers.fallback_solvers` until one verifies in numpy or an
    accurate per-second optimum proves λ <= 0 (module docstring); ``retry=False``: with
    ``solver`` alone."""
    solves: list[SolveInfo] = []
    tried: list[str] = []
    for name in fallback_solvers(solver) if retry else (solver,):
        for form in FORMS5:
            if name != solver and form == "substep":
                continue  # the second solver on the well-conditioned form only
            try:
                cert, info, value = _max_margin(data, sampling, name, form)
            except SolverError as exc:
                solves.append(failed_info(exc, f"sampled-data: max margin ({form})"))
                tried.append(f"{name} ({form}): failed")
                continue
            solves.append(info)
            lam_txt = "no value" if value is None else f"max lambda = {value:.3e}"
            if cert is not None:
                ver = verify_sampled(data, sampling, cert.p1, cert.p2, cert.sigma)
                if ver.holds:
                    return OwnSearch(cert, ver, tuple(solves), False, tuple(tried))
                lam_txt += ", certificate does not verify"
            tried.append(f"{name} ({form}): {info.status}, {lam_txt}")
            if form == "per second" and info.accurate and value is not None and value <= 0:
                return OwnSearch(None, None, tuple(solves), True, tuple(tried))
    return OwnSearch(None, None, tuple(solves), False, tuple(tried))


# -- the condition ----------------------------------------------------------------------
@dataclass(frozen=True)
class SampledReport:
    """Condition 5 in full: the sampled linear part, the certificate, its numbers."""

    sampling: Sampling
    rho: float
    rho_step: float
    h_rho: float
    certificate: SampledCertificate | None
    verification: SampledVerification | None
    same_as_lemma: bool
    solves: tuple[SolveInfo, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view (infinities as None: no bound on h)."""
        return plain({
            "sampling": self.sampling.as_dict(),
            "spectral_radius": self.rho,
            "spectral_radius_substep": self.rho_step,
            "h_max_spectral": self.h_rho,
            "h_max_certificate": self.verification.h_max if self.verification else None,
            "same_P_as_conditions_1_to_4": self.same_as_lemma,
            "certificate": self.certificate.as_dict() if self.certificate else None,
            "verification": self.verification.as_dict() if self.verification else None,
        }, finite=True)  # fmt: skip

    def format(self) -> str:
        """Two lines for the report."""
        s = self.sampling
        line = (
            f"sampled linear part ({s.label()}): rho(Phi) = {self.rho:.6g}, "
            f"rho < 1 for h < {self.h_rho:.4g} s"
        )
        v = self.verification
        if self.certificate is not None and v is not None:
            c = self.certificate
            which = "same P as conditions 1-4" if self.same_as_lemma else "own P"
            line += (
                f"\n  sampled-data certificate ({which}): P1 = {_fmt(c.p1)}, P2 = {_fmt(c.p2)}"
                f", kappa per sample = {v.kappa_sample:.6g}, decay rate {v.decay_rate:.4g} 1/s,"
                f" holds for h < {v.h_max:.4g} s"
            )
        return line


def sampled_condition(
    data: LemmaData,
    sampling: Sampling,
    lemma_cert: Certificate | None,
    solver: str,
    *,
    retry: bool = True,
) -> tuple[Condition, SampledReport]:
    """Decide condition 5; its margin is the decay rate −ln κ / dt of V (1/s); ``retry``
    as for :func:`~symtdc.lmi.check.check_lemma1`."""
    A = data.A()
    rho = spectral_radius(sample_matrix(A, sampling))
    rho_step = spectral_radius(step_matrix(A, sampling.dt))
    h_rho = h_rho_max(A, sampling.substeps)
    solves: list[SolveInfo] = []
    cert, ver, same = None, None, False
    if lemma_cert is not None and rho < 1:
        sig = lemma_cert.sigma if data.C > 0 else 0.0
        ver = verify_sampled(data, sampling, lemma_cert.p1, lemma_cert.p2, sig)
        if ver.holds:
            src = "the certificate of conditions 1-4, tau = dt sigma"
            cert = SampledCertificate(lemma_cert.p1, lemma_cert.p2, sig, src)
            same = True
        else:
            ver = None
    search = None
    if cert is None and rho < 1:
        search = own_certificate(data, sampling, solver, retry=retry)
        solves.extend(search.solves)
        if search.certificate is not None:
            cert, ver = search.certificate, search.verification
    rep = SampledReport(sampling, rho, rho_step, h_rho, cert, ver, same, tuple(solves))
    name = f"sampled-data ({sampling.label()})"  # the expression printed for condition 5
    rho_txt = f"rho(Phi) = {rho:.6g}"
    if cert is not None and ver is not None:
        which = (
            "same P as conditions 1-4" if same else "its own P (conditions 1-4's does not contract)"
        )
        detail = (
            f"{rho_txt} < 1; V(e+) <= kappa V(e) per substep with 1 - kappa = "
            f"{1 - ver.kappa:.4e} ({which}); the certificate holds for h < {ver.h_max:.4g} s, "
            f"rho < 1 for h < {h_rho:.4g} s"
        )
        return Condition("5", "holds", ver.decay_rate, name, "certificate", detail), rep
    if rho >= 1:  # the sampled linear part is unstable: why, and which h would do
        gain = sampling.dt * (data.l1 - data.t)
        i = int(np.argmax(gain))
        hint = (
            f"; dt (l1_{i + 1} - t_{i + 1}) = {gain[i]:.3g} (explicit Euler needs it below 2)"
            if gain[i] >= 2
            else ""
        )
        lim = f"h < {h_rho:.4g} s" if h_rho > 0 else "no h (A is not Hurwitz)"
        why = (
            f"rho(Phi) = {rho:.3g} >= 1: the sampled linear part (I + dt A)^{sampling.substeps} is "
            f"unstable, no P of any structure exists; rho < 1 needs {lim}{hint}"
        )
        return Condition("5", "fails", -math.log(rho) / sampling.h, name, "spectral radius",
                         why), rep  # fmt: skip
    assert search is not None
    if search.refuted:
        detail = (
            f"{rho_txt} < 1 but no diagonal P (and tau) makes M < 0 "
            f"({solves[-1].status}, max lambda <= 0 per second)"
        )
        return Condition("5", "fails", None, name, "solver optimum", detail), rep
    detail = (
        f"{rho_txt} < 1; no certificate verified and none refuted after "
        f"{len(search.tried)} attempts ({'; '.join(search.tried)})"
    )
    return Condition("5", "undecided", None, name, "solver failure", detail), rep
