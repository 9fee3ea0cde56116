"""``check_lemma1``: decide every condition of Lemma 1 (eq. (23)) with its margin.

The verdict uses one certificate (P, σ) for all four conditions: the one that minimises R
subject to Q ⪯ −I (programs.py). Conditions 2 and 4 are diagonal blocks of condition 1
(Q_(i,i) = 2 p1_i (t_i − l1_i) + p1_i²/σ, and the (n + i, n + i) entry is exactly the
left side of condition 4), so the certificate that proves 1 proves 2 and 4, and nothing
forces a different certificate for 3.

Evidence, strongest first: the gains alone (``data``); a certificate re-verified in numpy
(``certificate``); a closed-form bound (``analytic bound``); a bound from the solver's
dual re-verified in numpy (``dual bound``). A failing condition that none of these
confirms rests on the ``solver optimum`` and says so.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from symtdc.errors import UnknownNameError
from symtdc.lmi._data import LemmaData
from symtdc.lmi.certificate import Certificate, Verification, verify
from symtdc.lmi.errors import SolverError
from symtdc.lmi.programs import (
    FORMS,
    Form,
    LemmaProgram,
    MaxMargin,
    MinR,
    Solution,
    dual_margin_upper,
    dual_r_lower,
    sigma_for,
)
from symtdc.lmi.report import CONDITIONS, Condition, Lemma1Report
from symtdc.lmi.sampled import sampled_condition
from symtdc.lmi.sampling import Sampling
from symtdc.lmi.solvers import (
    DEFAULT_SOLVER,
    SolveInfo,
    check_solver,
    failed_info,
    fallback_solvers,
)

#: relative slack of σ for C̄ = 0: P P / σ ⪯ SIGMA_REL · I
SIGMA_REL = 1e-9
#: why condition 3 fails when condition 1 has no certificate
NO_R = "no certificate: condition 1 has none, so R of eq. (29) is undefined"


def check_lemma1(
    gains: object,
    lipschitz: float,
    *,
    solver: str = DEFAULT_SOLVER,
    form: Form = "joint",
    sampling: Sampling | None = None,
    retry: bool = True,
) -> Lemma1Report:
    """Decide the four conditions of Lemma 1 for observer gains and a Lipschitz bound C̄,
    and with ``sampling`` the sampled-data condition 5 of the observer that runs.

    Parameters
    ----------
    gains
        :class:`~symtdc.controllers.ObserverGains` (or gains holding them as
        ``.observer``, such as the velocity-free controller's).
    lipschitz
        C̄ >= 0 with ‖F(x1, x̂2) − F(x1, x2)‖ <= C̄ ‖e_x2‖; 0 for the F variants that do not
        depend on x̂2 (``paper``, ``tde``).
    solver
        An installed SDP solver known to cvxpy (``"CLARABEL"``, ``"SCS"``, ...).
    form
        ``"joint"`` (n small LMIs; default) or ``"full"`` (one 4n × 4n LMI, as printed).
    sampling
        The observer's discretisation (h, explicit Euler, substeps): adds condition 5
        (lmi/sampled.py). ``None``: the paper's four conditions only.
    retry
        Retry a failed solve with a second solver before calling a condition undecided
        (default). ``False`` for a search that only needs to know whether gains pass
        (:func:`~symtdc.lmi.design.design_gains`' probes): a retry there costs seconds
        (SCS) and can only turn "not proved" into "proved" on a candidate it then drops.

    Returns
    -------
    Lemma1Report
        ``holds``, the four conditions with verdicts and margins, ``failing``, the
        certificate and its numpy re-verification, the solves and their times.

    Raises
    ------
    ParameterError, DimensionError, UnknownNameError
        Bad input, before any solve (k1, k2, k3, χ must be > 0; C̄ finite and >= 0).
    SolverError
        Only when no condition fails and one could not be decided: every solve of it
        failed or gave an answer that cannot be confirmed (a certificate that does not
        verify, contradictory solves), with the requested solver and then with a second
        one (:func:`~symtdc.lmi.solvers.fallback_solvers`); its ``report`` holds the
        conditions, the undecided ones marked so. A condition that fails is decided
        whatever the others: the report says ``verdict == "fails"``.
    """
    data = LemmaData.from_gains(gains, lipschitz)
    obs = getattr(gains, "observer", gains)
    solver = check_solver(solver)
    if form not in FORMS:
        raise UnknownNameError(f"form: unknown {form!r}; expected one of {list(FORMS)}")
    r_an = data.analytic_r_lower()
    failures: list[SolverError] = []
    report = None
    solvers = fallback_solvers(solver) if retry else (solver,)
    for name in solvers:  # the requested solver, then a second one
        notes: list[str] = []
        if data.C == 0:
            notes.append(
                "Cbar = 0: sigma -> infinity is optimal; the certificate takes sigma so large "
                f"that P P / sigma <= {SIGMA_REL:g} I"
            )
        if failures:
            notes.append(f"conditions 1-4 by {name}: {failures[-1].solver} could not decide")
        try:
            prog = LemmaProgram(data.t, data.C, l1=data.l1, l2=data.l2, form=form)
            res = MinR(prog, data.chi).solve(data.w, name)
            if isinstance(res, Solution):
                report = _with_certificate(data, obs, prog, res, r_an, notes)
            else:
                report = _without_certificate(data, obs, prog, res, name, r_an, notes)
            break
        except SolverError as exc:
            failures.append(exc)
    if report is None:
        report = _undecided(data, obs, r_an, failures)
    if sampling is not None:
        cond5, rep5 = sampled_condition(data, sampling, report.certificate, solver, retry=retry)
        report = dataclasses.replace(
            report,
            conditions=(*report.conditions, cond5),
            sampled=rep5,
            solves=report.solves + rep5.solves,
        )
    if report.verdict == "undecided":  # nothing fails, something could not be decided
        raise SolverError(f"undecided: {report.summary()}", report.solver, None, report=report)
    return report


def _undecided(
    data: LemmaData,
    obs: object,
    r_an: float | None,
    failures: list[SolverError],
) -> Lemma1Report:
    """Conditions 1-4 when every solver failed on them: what the data and the analytic
    bounds decide (l1 <= t or t <= C̄ rule condition 1 out, t <= C̄ condition 4, and
    k1 <= the analytic lower bound of R condition 3), the rest undecided."""
    why = "; ".join(str(e) for e in failures)
    gap, tgap = data.l1 - data.t, data.t - data.C
    und = f"undecided: {why}"
    if np.any(gap <= 0) or np.any(tgap <= 0):
        i = int(np.argmin(np.minimum(gap, tgap)))
        cond1 = Condition(
            "1", "fails", None, CONDITIONS["1"][0], "analytic bound",
            f"no P, sigma gives Q < 0: a diagonal entry of Q is >= 0 for joint {i + 1} "
            f"(l1 = {data.l1[i]:.4g}, t = {data.t[i]:.4g}, Cbar = {data.C:.4g})",
        )  # fmt: skip
    else:
        cond1 = Condition("1", "undecided", None, CONDITIONS["1"][0], "solver failure", und)
    if r_an is not None and data.k1 <= r_an:
        cond3 = Condition(
            "3", "fails", None, CONDITIONS["3"][0], "analytic bound",
            f"every certificate has R >= {r_an:.4g} >= k1 = {data.k1:.4g}",
        )  # fmt: skip
    elif cond1.decided:
        cond3 = Condition("3", "fails", None, CONDITIONS["3"][0], "analytic bound", NO_R)
    else:
        cond3 = Condition("3", "undecided", None, CONDITIONS["3"][0], "solver failure", und)
    cond4 = _cond4_fails(data) or Condition(
        "4", "undecided", None, CONDITIONS["4"][0], "solver failure", und
    )
    solves = tuple(failed_info(e, "min R") for e in failures)
    notes = [f"conditions 1-4: every solver failed ({why})"]
    return _report(data, obs, (cond1, cond3, cond4), solves, notes, r_an)


def _report(
    data: LemmaData,
    obs: object,
    c134: tuple[Condition, Condition, Condition],
    solves: tuple[SolveInfo, ...],
    notes: list[str],
    r_lower: float | None,
    r_ev: str = "analytic bound",
    cert: Certificate | None = None,
    ver: Verification | None = None,
) -> Lemma1Report:
    """The report on conditions 1, 3, 4 and condition 2 (the data alone); without a
    certificate, R's bound is the analytic one."""
    gap = data.l1 - data.t
    worst = int(np.argmin(gap))
    ok = bool(np.all(gap > 0))
    detail = (
        f"min_i (l1_i - t_i) = {gap[worst]:.4g} > 0"
        if ok
        else f"l1_{worst + 1} - t_{worst + 1} = {gap[worst]:.4g} <= 0"
    )
    cond2 = Condition("2", "holds" if ok else "fails", float(gap[worst]), CONDITIONS["2"][0],
                      "data", detail)  # fmt: skip
    return Lemma1Report(
        conditions=(c134[0], cond2, *c134[1:]),
        gains=obs.as_dict(),  # type: ignore[attr-defined]
        lipschitz=data.C,
        certificate=cert,
        verification=ver,
        R_lower=r_lower,
        R_lower_evidence=r_ev if r_lower is not None else "",
        solves=solves,
        notes=tuple(notes),
    )


def _cond4_fails(data: LemmaData) -> Condition | None:
    """Condition 4 when some t_i <= C̄: it fails for every P2, σ (AM-GM); else None."""
    tgap = data.t - data.C
    if np.all(tgap > 0):
        return None
    i = int(np.argmin(tgap))
    return Condition(
        "4", "fails", float(2 * tgap[i]), CONDITIONS["4"][0], "analytic bound",
        f"t_{i + 1} = {data.t[i]:.4g} <= Cbar = {data.C:.4g}: -2 p2 t + p2^2/sigma + sigma "
        f"Cbar^2 >= 2 p2 (Cbar - t) >= 0 for every p2, sigma (AM-GM)",
    )  # fmt: skip


def _with_certificate(
    data: LemmaData,
    obs: object,
    prog: LemmaProgram,
    res: Solution,
    r_an: float | None,
    notes: list[str],
) -> Lemma1Report:
    info = res.info
    p = np.r_[res.p1, res.p2]
    sigma = sigma_for(data.C, res.s, p, SIGMA_REL)
    if not (np.isfinite(sigma) and sigma > 0 and np.all(np.isfinite(p))):
        raise _unusable(info, f"returned {info.status!r} with an unusable certificate "
                        f"(sigma = {sigma!r})")  # fmt: skip
    cert = Certificate(
        p1=tuple(res.p1),
        p2=tuple(res.p2),
        sigma=sigma,
        claimed_Lambda=1.0 - (SIGMA_REL if data.C == 0 else 0.0),
        claimed_R=res.value / (1.0 - (SIGMA_REL if data.C == 0 else 0.0)),
        source=f"{info.solver}: min R subject to Q <= -I",
    )
    ver = verify(data, cert)
    if not ver.holds["1"]:
        raise _unusable(info, f"returned {info.status!r}, but its certificate fails "
                        f"re-verification in numpy (lambda_max(Q) = {ver.lambda_max_Q:.3e}, "
                        f"P positive: {ver.p_ok}); the solution is not usable")  # fmt: skip
    if ver.mismatches:
        notes.append("certificate claims not met within tolerance: " + "; ".join(ver.mismatches))
    if not info.accurate:
        notes.append(f"solver status {info.status!r}: margins near zero are not reliable")
    cond1 = Condition(
        "1", "holds", ver.decay_rate, CONDITIONS["1"][0], "certificate",
        f"lambda_max(Q) = {ver.lambda_max_Q:.4e} < 0, decay rate {ver.decay_rate:.4g} 1/s",
    )  # fmt: skip
    worst4 = int(np.argmax(np.asarray(ver.cond4) / np.asarray(cert.p2)))
    cond4 = Condition(
        "4", "holds" if ver.holds["4"] else "fails", ver.cond4_margin, CONDITIONS["4"][0],
        "certificate",
        f"max_i (-2 p2_i t_i + p2_i^2/sigma + sigma Cbar^2) = {ver.cond4[worst4]:.4e} "
        f"(joint {worst4 + 1})",
    )  # fmt: skip
    r_dual = None
    if res.duals is not None:
        r_dual = dual_r_lower(prog.blocks, res.duals, data.w, data.chi, data.C)
    lows = [(v, k) for v, k in ((r_an, "analytic bound"), (r_dual, "dual bound")) if v is not None]
    r_lower, r_ev = max(lows) if lows else (None, "")
    assert ver.R is not None and ver.eta is not None
    if ver.holds["3"]:
        cond3 = Condition(
            "3", "holds", ver.eta, CONDITIONS["3"][0], "certificate",
            f"k1 - R = {ver.eta:.4e} > 0 (k1 = {data.k1:.4g}, R = {ver.R:.4g})",
        )  # fmt: skip
    else:
        if r_an is not None and data.k1 <= r_an:
            ev = "analytic bound"
        elif r_dual is not None and data.k1 <= r_dual:
            ev = "dual bound"
        else:
            if not info.accurate:
                raise SolverError(
                    f"min R: status {info.status!r}, and no independent bound confirms "
                    f"that k1 = {data.k1:.6g} <= min R (R of the certificate {ver.R:.6g})",
                    info.solver,
                    info.status,
                )
            ev = "solver optimum"
        bound = f"; every certificate has R >= {r_lower:.4g}" if r_lower is not None else ""
        cond3 = Condition(
            "3", "fails", ver.eta, CONDITIONS["3"][0], ev,
            f"k1 - R = {ver.eta:.4e} <= 0 (k1 = {data.k1:.4g}, smallest R = {ver.R:.4g}{bound})",
        )  # fmt: skip
    notes.append(
        "one certificate for all conditions: the one minimising R; conditions 2 and 4 are "
        "diagonal blocks of condition 1, so it proves them too"
    )
    conds = (cond1, cond3, cond4)
    return _report(data, obs, conds, (info,), notes, r_lower, r_ev, cert, ver)


def _unusable(info: SolveInfo, what: str) -> SolverError:
    """min R's answer from ``info.solver`` that cannot be used: ``what`` it returned."""
    return SolverError(f"min R: {info.solver} {what}", info.solver, info.status)


def _without_certificate(
    data: LemmaData,
    obs: object,
    prog: LemmaProgram,
    info: SolveInfo,
    solver: str,
    r_an: float | None,
    notes: list[str],
) -> Lemma1Report:
    mm = MaxMargin(prog, "trace").solve(solver)
    solves = (info, mm.info)
    best = mm.value
    nu = dual_margin_upper(prog.blocks, mm.duals, data.C) if mm.duals is not None else None
    gap = data.l1 - data.t
    tgap = data.t - data.C
    if np.any(gap <= 0):
        i = int(np.argmin(gap))
        ev, why = "analytic bound", f"Q_({i + 1},{i + 1}) >= 0 because l1_{i + 1} <= t_{i + 1}"
    elif np.any(tgap <= 0):
        i = int(np.argmin(tgap))
        ev, why = (
            "analytic bound",
            f"Q_({data.n + i + 1},{data.n + i + 1}) >= 2 p2 (Cbar - t_{i + 1}) >= 0 because "
            f"t_{i + 1} = {data.t[i]:.4g} <= Cbar = {data.C:.4g}",
        )
    elif nu is not None and nu < 0:
        ev, why = "dual bound", f"dual bound {nu:.4e} < 0"
    else:
        if best > 0 or not info.accurate:
            raise SolverError(
                f"condition 1: min R came back {info.status!r} but max -lambda_max(Q) over "
                f"tr P = 1 is {best:.3e} and no bound confirms infeasibility",
                solver,
                info.status,
            )
        ev, why = "solver optimum", "no independent bound"
    cond1 = Condition(
        "1", "fails", best, CONDITIONS["1"][0], ev,
        f"no P, sigma gives Q < 0: max -lambda_max(Q) over tr P = 1 is {best:.4e} <= 0 ({why})",
    )  # fmt: skip
    r_detail = NO_R
    if r_an is not None and data.k1 <= r_an:
        r_detail += f"; and every certificate would have R >= {r_an:.4g} >= k1 = {data.k1:.4g}"
    cond3 = Condition("3", "fails", None, CONDITIONS["3"][0], ev, r_detail)
    own = float(2 * np.min(tgap))
    cond4 = _cond4_fails(data) or Condition(
        "4", "holds", own, CONDITIONS["4"][0], "analytic bound",
        f"holds only with its own P2, sigma (p2_i = sigma Cbar; best margin 2 (min t - Cbar)"
        f" = {own:.4g}), which is no certificate of condition 1",
    )  # fmt: skip
    notes.append(f"condition 1 infeasible; best margin from {mm.info.solver} ({mm.info.status})")
    return _report(data, obs, (cond1, cond3, cond4), solves, notes, r_an)
