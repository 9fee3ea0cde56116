"""Lemma 1 and the sampled-data condition 5 for the observer of one resolved experiment.

One rule, used by ``symtdc simulate --require-lmi`` and by ``symtdc tune``'s Lemma 1
constraint (:func:`lemma1_constraint`), so that a tuned gain set passes ``--require-lmi``
on its scenario:

- C̄ of the run's F variant (``lipschitz_bound``) over the box the run's reference visits
  (:func:`symtdc.lmi.box.reference_box` at the run's horizon and step, docs/lmi.md §13),
  as ``symtdc lmi check`` takes it;
- condition 5 at the run's h and the observer's substeps (explicit Euler).

C̄ and the sampling depend on the experiment only, so they are computed once and the
returned check is called per gain set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from symtdc.errors import ParameterError
from symtdc.lmi.box import reference_box
from symtdc.lmi.check import check_lemma1
from symtdc.lmi.errors import SolverError
from symtdc.lmi.lipschitz import lipschitz_bound
from symtdc.lmi.report import Lemma1Report
from symtdc.lmi.sampling import Sampling


@dataclass(frozen=True)
class RunLemma1:
    """The five-condition check of one run's observer: call it with gains.

    Attributes
    ----------
    cbar
        C̄ of the run's F variant over the run's reference box.
    sampling
        The run's h and the observer's substeps (explicit Euler).
    """

    cbar: float
    sampling: Sampling

    def __call__(self, gains: Any) -> Lemma1Report:
        """Lemma 1's four conditions and condition 5 for ``gains``."""
        return check_lemma1(gains, self.cbar, sampling=self.sampling)

    @property
    def rule(self) -> str:
        """What is checked, in one line (kept in ``symtdc tune``'s spec for resume)."""
        return f"Lemma 1 conditions 1-5, Cbar = {self.cbar!r}, {self.sampling.label()}"


def run_lemma1(resolved: Any) -> RunLemma1:
    """The five-condition check of the observer that ``resolved`` runs.

    Parameters
    ----------
    resolved
        A resolved :class:`~symtdc.experiment.Experiment` with an observer
        (``resolved.observer`` not None).

    Returns
    -------
    RunLemma1
        ``gains -> Lemma1Report`` with the four conditions of Lemma 1 and condition 5,
        for C̄ over the run's reference box and the run's sampling.

    Raises
    ------
    ParameterError
        The run has no observer, or its reference is not finite on the horizon.
    """
    obs = resolved.observer
    if obs is None:
        raise ParameterError("Lemma 1: the run has no observer (velocity 'observer')")
    n, st = resolved.params.n, resolved.settings
    q_max, dq_max = reference_box(resolved.reference, n, time=st.time, h=st.h)
    cbar = lipschitz_bound(obs.F, n, model=obs.model, q_max=q_max, dq_max=dq_max).used
    return RunLemma1(float(cbar), Sampling(st.h, obs.substeps))


@dataclass(frozen=True)
class Lemma1Constraint:
    """``symtdc tune``'s Lemma 1 constraint: ``gains -> (violation, summary)``.

    The check ``simulate --require-lmi`` performs (:class:`RunLemma1`). Violation: 0 when
    every condition holds, else per failing condition 1e-6 + |margin| / (1 + |margin|)
    (1 without a margin); 1 when the solver cannot decide.
    """

    report_of: RunLemma1

    def __call__(self, gains: Any) -> tuple[float, str]:
        """The violation and the report's one-line summary for ``gains``."""
        try:
            rep = self.report_of(gains)
        except (SolverError, ValueError) as exc:
            return 1.0, f"Lemma 1 not decided ({exc})"
        if rep.holds:
            return 0.0, rep.summary()
        v = sum(
            1e-6 + (abs(c.margin) / (1 + abs(c.margin)) if c.margin is not None else 1.0)
            for c in rep.conditions
            if not c.holds
        )
        return float(v), rep.summary()

    @property
    def rule(self) -> str:
        """What is checked (:attr:`RunLemma1.rule`), kept in a tune's spec for resume."""
        return self.report_of.rule


def lemma1_constraint(resolved: Any) -> Lemma1Constraint | None:
    """The tuner's Lemma 1 constraint for the run's observer, or None without an observer
    (C̄ over the run's reference box, condition 5 at the run's h and substeps)."""
    if resolved.observer is None:
        return None
    return Lemma1Constraint(run_lemma1(resolved))
