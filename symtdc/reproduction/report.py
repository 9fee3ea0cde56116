# ruff: noqa: E501  (the table of choices is prose, one row per line)
"""report.md: the choices, the comparison with the paper and why the numbers differ."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from symtdc.lemma2 import Lemma2Report
from symtdc.reproduction.erratum import ADOPTED, CANDIDATES, HEADER, Evidence
from symtdc.reproduction.paper_values import TABLE1, TITLES
from symtdc.reproduction.runs import Outcome
from symtdc.reproduction.tables import markdown

#: every interpretation choice the reproduction makes, by equation
CHOICES: tuple[tuple[str, str, str], ...] = (
    ("(48)", "plant", "eq. (48) exactly as printed (`printed`): the paper's gains diverge on the consistent model (docs/models.md); `lagrange` is in the ablation"),
    ("(48)", "friction", "f = 0.02 sign(q̇), sign(0) = 0, integrated by RK4 with 4 steps per sample"),
    ("§5", "horizon and start", "10 s; q(0) = q_d(0), q̇(0) = 0 (the paper states neither); q̇(0) = q̇_d(0) is in the ablation"),
    ("(3), (4)", "q̈_{t−L}", "`ideal`: the plant's acceleration at the end of the interval over which τ_{t−L} was applied; L = h = 1 ms"),
    ("(3)", "histories before t = L", "warm start: filled from the first measurement; torque history 0"),
    ("(13), (15)", "gradient term", "ε̂ = K_GE Δ with Δ = ė + K_D e + K_P ∫e dt (eq. (12) integrated); ∫e by the rectangle rule"),
    ("(13)", "K_P, K_D", "K_P = β K_S, K_D = K_S + β I"),
    ("(14)", "adaptive law", "`printed`: K̂̇_GE,i = (ψ/α)|S_i| − ε_i with ε = Δ̇ (the law that makes (42) give (43)); K̂_GE ≥ 0 by projection; `plestan` in the ablation"),
    ("[9]", "comparison controller", "Baek et al.'s law could not be found; Plestan-type law K̇_i = |S_i| sgn(|S_i| − ψ)/α while K_i > μ, else μ, with μ = 0.01 (ours), K(0) = 0, per joint"),
    ("§5, [9]", "comparison controller's M̄", "erratum: M̄ = diag{0.1, 0.09}, a decimal slip in the printed diag{1, 0.9}, which fails Lemma 2 (see the erratum section); the printed M̄ is in the ablation"),
    ("(18)", "observer correction", "−L2 e_x1 instead of the printed −L2 e_x2 (docs/choices.md)"),
    ("(18)", "F", "`paper`: F = q̈_{t−L}, the TDE's delayed acceleration, held over the sample; `tde` and `model` in the ablation"),
    ("(18)", "discretization", "explicit Euler over [t_k, t_{k+1}) with q_k and τ_k held, 1 step per sample; x̂(0) = (q(0), −T q(0))"),
    ("(21)", "estimates", "q̇̂ = x̂2 + T x̂1; q̈̂_{t−L} = mean rate of q̇̂ over the sample before, paired with τ_{t−L}; position term uses the measured q"),
    ("Table 1", "e_r", "min and max of |e| over the samples of the whole horizon, start transient included"),
)  # fmt: skip


@dataclass
class ReportParts:
    """What the report is made from; later sections stay empty until they have run."""

    header: str
    main: dict[str, Outcome]
    table1_md: str
    lemma2: dict[str, dict[str, Lemma2Report]]
    erratum: list[Evidence] = field(default_factory=list)
    ablation: list[Outcome] = field(default_factory=list)
    sensitivity: str = ""
    noise: str = ""
    tuned: str = ""
    notes: list[str] = field(default_factory=list)


def _late_error(out: Outcome, after: float = 1.0) -> list[float]:
    t, e = out.signal("t"), out.signal("e")
    keep = t >= after
    if not keep.any():
        return [float("nan")] * e.shape[1]
    return np.abs(e[keep]).max(axis=0).tolist()


def _differences(parts: ReportParts) -> str:
    lines = []
    for name, out in parts.main.items():
        ours = out.e_max()
        paper = [TABLE1[name][0][1], TABLE1[name][1][1]]
        late = _late_error(out)
        l2 = parts.lemma2.get(name, {})
        l2_text = "; ".join(
            f"`{m}` {r.worst.norm:.3f} ({'holds' if r.holds else 'fails'})" for m, r in l2.items()
        )
        if out.diverged_at is None:
            after = f"After the first second |e| stays below {late[0]:.3g}, {late[1]:.3g} rad."
        else:
            after = f"It {out.status}; the values are over the samples before that."
        lines.append(
            f"- **{TITLES[name]}**: e_max = {ours[0]:.4g}, {ours[1]:.4g} rad against the paper's "
            f"{paper[0]:.4g}, {paper[1]:.4g}. {after} Lemma 2, worst ‖I − M⁻¹M̄‖₂ over q_d(t): "
            f"{l2_text}."
        )
    return "\n".join(lines)


def _erratum(parts: ReportParts) -> str:
    if not parts.erratum:
        return "_not run yet_\n"
    table = markdown(HEADER, [e.row() for e in parts.erratum])
    by = {e.label: e for e in parts.erratum}
    a, p = by[ADOPTED], by["as printed"]
    runners = [e.label for e in parts.erratum if e.shape_ok]
    return (
        table
        + f"""
As printed, M̄ = diag{{{p.Mbar[0]:g}, {p.Mbar[1]:g}}} fails Lemma 2 by far (worst norm
{p.lemma2_worst:.3f}) and the controller {p.status}: it cannot have made Figures 5–7.
Readings that run with the shape the paper describes (joint 1's error the larger, torque
fluctuation below conventional TDC's): {", ".join(runners) or "none"}. The adopted reading,
**{ADOPTED}** M̄ = diag{{{a.Mbar[0]:g}, {a.Mbar[1]:g}}} ({CANDIDATES[ADOPTED][1]}), is one
misprint, keeps M̄1 > M̄2 like the paper's other two M̄ (and M11 > M22), passes Lemma 2
(worst {a.lemma2_worst:.3f} on `printed`, {a.lemma2_worst_lagrange:.3f} on `lagrange`) and
lands within {100 * a.distance:.1f} % of the paper's Table 1 row. Scaling the printed
M̄ by s, the distance to Table 1 is smallest at s ≈ 0.1 (docs/choices.md). Erratum file:
`erratum.csv`.
"""
    )


def _ablation(parts: ReportParts) -> str:
    if not parts.ablation:
        return "_not run yet_\n"
    base = np.array(parts.ablation[0].e_max())
    rows = []
    for o in parts.ablation:
        e = o.e_max()
        d = [e[0] - base[0], e[1] - base[1]] if o.case.experiment.controller != "agsm" else ["", ""]
        rows.append([o.label, o.case.note, o.status, e[0], e[1], *d])
    return markdown(
        ["change", "equation and choice", "status", "e_max1 (rad)", "e_max2 (rad)", "Δ1", "Δ2"],
        rows,
    )


def render(parts: ReportParts) -> str:
    """The whole report.md."""
    choices = markdown(["eq.", "open point", "what this run does"], CHOICES)
    notes = "\n".join(f"- {x}" for x in parts.notes) or "- none"
    return f"""# Reproduction of "Velocity-Free Adaptive Time Delay Control of Robotic System"

{parts.header}

## Table 1, ours beside the paper's

{parts.table1_md}
Figures 2–13: `fig02.png` … `fig13.png` (each shows what the paper's figure of that number
shows).

## Interpretation choices

{choices}
## Where our numbers differ from the paper's, and why

{_differences(parts)}

Reading the numbers:

- The paper gives neither the initial state nor the integrator; e_r starting at 0 suggests
  q(0) = q_d(0). With q̇(0) = 0 against q̇_d(0) = 2π rad/s, the start transient sets e_max
  for every controller; the ablation shows how much the initial velocity moves it.
- Lemma 2 asks ‖I − M(q)⁻¹M̄‖₂ < 1 (`symtdc tde check`, docs/tde.md). When it fails the
  TDE loop is unstable and the controller diverges within milliseconds, whatever its other
  gains. With the printed M̄ = diag{{1, 0.9}} the comparison controller's second entry is
  above 2 M22 = 0.64 on both models, so the norm exceeds 1 at every configuration: hence
  the erratum below. The same test explains why the paper's conventional TDC runs on
  `printed` and not on `lagrange` (docs/models.md).
- With M̄ ≪ M (the proposed M̄ = diag{{0.05, 0.04}}) the norm is close to 1: the TDE loop is
  stable but slow, q̈_k ≈ (I − M⁻¹M̄) q̈_{{k−1}} + M⁻¹M̄ u, so the acceleration follows its
  demand with a time constant of h/(1 − ‖·‖), tens of milliseconds; the gradient term
  then has to make up the lag.

## Erratum: the comparison controller's M̄

{_erratum(parts)}
## Ablation: how much each open choice moves the proposed control's e_r

The last rows run the comparison controller with the printed M̄ and with the erratum (Δ
is against the proposed control's baseline, so left empty for them).

{_ablation(parts)}
## Remark 4 (sensitivity)

{parts.sensitivity or "_not run (use --sensitivity)_"}

## Sensor noise

{parts.noise or "_not run (use --noise)_"}

## Tuned comparison (like for like, noisy positions)

{parts.tuned or "_not run (use --tuned)_"}

## Notes

{notes}
"""
