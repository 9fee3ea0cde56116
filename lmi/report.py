"""Result objects of the check: one condition, and the report of Lemma 1."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from symtdc._outputs import plain, record
from symtdc.lmi.certificate import TOLERANCES, Certificate, Verification
from symtdc.lmi.solvers import SolveInfo

if TYPE_CHECKING:
    from symtdc.lmi.sampled import SampledReport

Verdict = Literal["holds", "fails", "undecided"]

#: names, expressions and margin definitions of the four conditions of eq. (23)
CONDITIONS: dict[str, tuple[str, str]] = {
    "1": (
        "P A + A^T P + P P / sigma + phi < 0",
        "decay rate -lambda_max(P^-1/2 Q P^-1/2) of the verdict certificate (1/s); "
        "without a certificate, the best -lambda_max(Q) over tr P = 1 (<= 0)",
    ),
    "2": ("l1_i > t_i for every joint", "min_i (l1_i - t_i) (1/s)"),
    "3": ("k1 - R = eta > 0, R of eq. (29)", "eta = k1 - R of the verdict certificate (rad/s)"),
    "4": (
        "-2 P2 T + P2 P2 / sigma + sigma Cbar^2 I < 0",
        "min_i (2 t_i - p2_i / sigma - sigma Cbar^2 / p2_i) (1/s)",
    ),
    "5": (
        "sampled-data: (I + dt A)^T P (I + dt A) - P < 0, Delta F by the S-procedure",
        "decay rate -ln(kappa)/dt of V = e^T P e over the sampled linear part (1/s); "
        "when rho(Phi) >= 1, -ln(rho)/h (< 0)",
    ),
}


@dataclass(frozen=True)
class Condition:
    """One condition of eq. (23) with its verdict.

    Attributes
    ----------
    name
        ``"1"`` ... ``"4"``.
    verdict
        ``"holds"``, ``"fails"``, or ``"undecided"`` when no solve could decide it (every
        retry failed or gave nothing that verifies; ``evidence`` is ``"solver failure"``).
    margin
        Signed margin (definition in ``margin_definition``), ``None`` when there is none.
    expression
        The condition as text.
    evidence
        What the verdict rests on: ``"certificate"`` (verified in numpy), ``"data"`` (the
        gains alone), ``"analytic bound"``, ``"dual bound"`` (verified in numpy), or
        ``"solver optimum"`` (a fail that no independent bound confirms), or
        ``"solver failure"`` (undecided).
    detail
        One line of explanation.
    """

    name: str
    verdict: Verdict
    margin: float | None
    expression: str
    evidence: str
    detail: str = ""

    @property
    def holds(self) -> bool:
        """True when the verdict is ``"holds"``."""
        return self.verdict == "holds"

    @property
    def decided(self) -> bool:
        """False when the verdict is ``"undecided"``."""
        return self.verdict != "undecided"

    @property
    def margin_definition(self) -> str:
        """What ``margin`` measures."""
        return CONDITIONS[self.name][1]

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view: the fields and ``margin_definition``, the expression second."""
        d = {**record(self), "margin_definition": self.margin_definition}
        keys = ("name", "expression", "verdict", "margin", "margin_definition", "evidence")
        return {k: d[k] for k in (*keys, "detail")}


@dataclass(frozen=True)
class Lemma1Report:
    """Verdict of Lemma 1 on one set of observer gains and one C̄.

    Attributes
    ----------
    conditions
        The four conditions, in order.
    gains
        The observer gains checked (``ObserverGains.as_dict()``).
    lipschitz
        C̄ used.
    certificate
        The one certificate (P, σ) every verdict uses, or ``None`` when condition 1 has
        none.
    verification
        Its numpy re-verification.
    R_lower
        A proven lower bound on R over all certificates (analytic or dual), if any.
    solves
        The solver calls made.
    notes
        Remarks (which certificate, which bound, inaccuracies).
    sampled
        Condition 5 in full (the sampled linear part and its certificate), or ``None``
        when only the paper's four conditions were checked.
    """

    conditions: tuple[Condition, ...]
    gains: dict[str, Any]
    lipschitz: float
    certificate: Certificate | None
    verification: Verification | None
    R_lower: float | None
    R_lower_evidence: str
    solves: tuple[SolveInfo, ...]
    notes: tuple[str, ...] = field(default=())
    sampled: SampledReport | None = None

    @property
    def holds(self) -> bool:
        """True when every condition checked holds (four, or five with condition 5)."""
        return all(c.holds for c in self.conditions)

    @property
    def verdict(self) -> Verdict:
        """``"fails"`` when a decided condition fails (whatever the undecided ones),
        ``"holds"`` when every condition holds, else ``"undecided"``."""
        if any(c.verdict == "fails" for c in self.conditions):
            return "fails"
        return "holds" if self.holds else "undecided"

    @property
    def failing(self) -> list[str]:
        """One human-readable line per failing condition, e.g.
        ``"condition 3: k1 - R = -5.52e+00 <= 0"``."""
        return [f"condition {c.name}: {c.detail}" for c in self.conditions if c.verdict == "fails"]

    @property
    def undecided(self) -> list[str]:
        """One line per condition no solve could decide."""
        return [f"condition {c.name}: {c.detail}" for c in self.conditions if not c.decided]

    @property
    def solver(self) -> str:
        """Name of the solver used."""
        return self.solves[0].solver if self.solves else ""

    def condition(self, name: str | int) -> Condition:
        """Condition ``name`` (1 ... 4, and 5 when the sampled-data condition was checked)."""
        for c in self.conditions:
            if c.name == str(name):
                return c
        names = ", ".join(c.name for c in self.conditions)
        raise KeyError(f"no condition {name!r}; expected one of {names}")

    def summary(self) -> str:
        """One line: the verdict and the failing conditions."""
        what = "Lemma 1" if self.sampled is None else "Lemma 1 with the sampled-data condition"
        if self.holds:
            return f"{what} holds (Cbar = {self.lipschitz:.6g})"
        lines = self.failing if self.verdict == "fails" else self.undecided
        text = f"{what} {self.verdict} (Cbar = {self.lipschitz:.6g}): " + "; ".join(lines)
        if self.verdict == "fails" and self.undecided:
            names = ", ".join(c.name for c in self.conditions if not c.decided)
            text += f" (undecided: condition {names})"
        return text

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view (no infinities or NaNs)."""
        cert = None
        if self.certificate is not None:  # with what numpy finds (None without it)
            found = ("Lambda", "R", "eta", "decay_rate")
            cert = self.certificate.as_dict() | {
                k: getattr(self.verification, k, None) for k in found
            }
        return plain(
            {
                "holds": self.holds,
                "verdict": self.verdict,
                "summary": self.summary(),
                "failing": self.failing,
                "undecided": self.undecided,
                "conditions": [c.as_dict() for c in self.conditions],
                "gains": self.gains,
                "lipschitz": self.lipschitz,
                "certificate": cert,
                "verification": self.verification.as_dict() if self.verification else None,
                "R_lower": self.R_lower,
                "R_lower_evidence": self.R_lower_evidence,
                "solver": self.solver,
                "solves": [s.as_dict() for s in self.solves],
                "solve_time_s": sum(s.solve_time for s in self.solves),
                "tolerances": TOLERANCES,
                "notes": list(self.notes),
                "sampled_data": self.sampled.as_dict() if self.sampled else None,
            },
            finite=True,
        )

    def format(self) -> str:
        """A readable multi-line report."""
        lines = [self.summary()]
        for c in self.conditions:
            m = "   n/a" if c.margin is None else f"{c.margin:+.4e}"
            lines.append(
                f"  {_MARK[c.verdict]} condition {c.name}: {c.expression:<44} "
                f"margin {m}  [{c.evidence}]"
            )
            if c.detail:
                lines.append(f"       {c.detail}")
        if self.certificate is not None and self.verification is not None:
            v = self.verification
            lines.append(
                f"  certificate: P1 = {_fmt(self.certificate.p1)}, P2 = "
                f"{_fmt(self.certificate.p2)}, sigma = {self.certificate.sigma:.4g}"
            )
            r = "n/a" if v.R is None else f"{v.R:.6g}"
            lines.append(f"  Lambda = {v.Lambda:.6g}, R = {r}, decay rate = {v.decay_rate:.6g} 1/s")
        if self.sampled is not None:
            lines.append("  " + self.sampled.format())
        if self.R_lower is not None:
            lines.append(f"  proven lower bound on R: {self.R_lower:.6g} ({self.R_lower_evidence})")
        for s in self.solves:
            lines.append(f"  solver {s.solver} ({s.what}): {s.status}, {1e3 * s.solve_time:.2f} ms")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


#: the mark of each verdict in the report's table
_MARK: dict[str, str] = {"holds": "ok  ", "fails": "FAIL", "undecided": "??  "}


def _fmt(x: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"
