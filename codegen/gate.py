"""The release gate: the loop that ships is the loop that was checked.

Before ``symtdc codegen`` writes firmware, and as the last check of ``symtdc tune``, the
gate runs, on the host, exactly the closed loop that is exported (same controller,
gains, h, delay, observer and plant substeps, reference, horizon, and the *exported*
sensing, e.g. ``difference`` for velocity-free: encoders only) and the certificates that
apply to it:

- **closed loop**: the experiment's horizon without divergence (compiled with gcc when
  the integrator is ``rk`` and gcc is on PATH, else through CasADi);
- **Lemma 1** (controllers on the observer): the five conditions of
  ``symtdc simulate --require-lmi`` (:func:`symtdc.lmi.run_check.run_lemma1`: C̄ over the
  run's reference box, the sampled-data condition 5 at the run's h and observer
  substeps);
- **Lemma 2** (controllers with M̄): ‖I − M(q)⁻¹M̄‖₂ < 1 over the run's reference and its
  box, as ``symtdc simulate --require-tde`` (:func:`run_lemma2`).

Each check is one line that names what failed ("Lemma 1 condition 5 (sampled-data)
fails: rho(Phi) = 1.49 >= 1 ...", "host closed loop diverged at t = 0.033 s").
"""

from __future__ import annotations

import dataclasses
import re
import time
from dataclasses import dataclass, field
from typing import Any

from symtdc._outputs import plain
from symtdc.errors import DivergenceError

#: names of the checks, in the order the gate runs them
CHECKS: tuple[str, ...] = ("closed loop", "Lemma 1", "Lemma 2")


@dataclass(frozen=True)
class GateCheck:
    """One check of the gate.

    Attributes
    ----------
    name
        One of :data:`CHECKS`.
    holds
        True when the check passed.
    summary
        One line: what was checked and its verdict.
    failures
        One line per failing part, naming it (empty when it holds).
    details
        Plain-JSON record of the check (the report of Lemma 1 or 2, the run's metrics)
        and its wall time, ``seconds``.
    """

    name: str
    holds: bool
    summary: str
    failures: tuple[str, ...] = ()
    details: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view."""
        return {
            "holds": self.holds,
            "summary": self.summary,
            "failures": list(self.failures),
            **self.details,
        }


@dataclass(frozen=True)
class GateReport:
    """What the gate found on one exported loop.

    Attributes
    ----------
    checks
        The checks that apply, in the order of :data:`CHECKS`.
    scenario
        The loop checked: controller, velocity, measurement, h, d, substeps, horizon.
    seconds
        Wall time of the whole gate.
    """

    checks: tuple[GateCheck, ...]
    scenario: dict[str, Any]
    seconds: float

    @property
    def passed(self) -> bool:
        """Every check that applies holds."""
        return all(c.holds for c in self.checks)

    @property
    def failures(self) -> list[str]:
        """One line per failing part of every check."""
        return [f for c in self.checks for f in c.failures]

    def check(self, name: str) -> GateCheck | None:
        """The check ``name`` (one of :data:`CHECKS`), or None when it does not apply."""
        return next((c for c in self.checks if c.name == name), None)

    def lines(self) -> list[str]:
        """Human-readable report: a head line, then one line per check."""
        head = f"release gate ({self.seconds:.1f} s): " + ("passed" if self.passed else "FAILED")
        return [head] + [f"  {'ok  ' if c.holds else 'FAIL'} {c.summary}" for c in self.checks]

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view (as recorded in the export's manifest)."""
        return {
            "passed": self.passed,
            "seconds": self.seconds,
            "scenario": self.scenario,
            "failures": self.failures,
            "checks": {c.name: c.as_dict() for c in self.checks},
            "not_applicable": [n for n in CHECKS if self.check(n) is None],
        }


def run_lemma2(resolved: Any) -> Any:
    """Lemma 2 for the run's M̄ over its reference trajectory and horizon, as
    ``symtdc simulate --require-tde`` checks it (the verdict only: no optimal M̄, no
    range of passing scales).

    Returns
    -------
    symtdc.lemma2.Lemma2Report
        The report; ``.holds`` is the verdict.
    """
    from symtdc.lemma2 import Region, check_lemma2
    from symtdc.models import build_model

    params = resolved.params
    mbar = resolved.gains.values()["Mbar"]
    st = resolved.settings
    region = Region(time=st.time, step=min(st.h, 1e-3))
    model = resolved.model or build_model(resolved.model_spec, params.n)
    return check_lemma2(
        model, params, mbar, resolved.reference, region, optimise=False, scales=False
    )


def scenario_of(experiment: Any, resolved: Any) -> dict[str, Any]:
    """The loop the gate checks, as plain data."""
    st = resolved.settings
    obs = resolved.observer
    return {
        "controller": experiment.controller,
        "model": resolved.model_spec,
        "n": resolved.params.n,
        "velocity": resolved.velocity,
        "measurement": experiment.measurement,
        "adaptive": resolved.adaptive,
        "h": st.h,
        "delay_steps": experiment.delay_steps,
        "time": st.time,
        "integrator": st.integrator.name,
        "substeps": st.integrator.substeps,
        "observer_substeps": None if obs is None else obs.substeps,
        "observer_f": None if obs is None else obs.F,
        "reference": resolved.reference.text,
        "noise_std": st.noise_std,
        "encoder_counts": st.encoder_counts,
    }


def release_gate(
    experiment: Any,
    resolved: Any | None = None,
    *,
    gains: Any | None = None,
    cache: str | None = None,
    compiled: bool | None = None,
) -> GateReport:
    """Run the gate (module docstring) on the loop ``experiment`` describes.

    Parameters
    ----------
    experiment
        The :class:`~symtdc.experiment.Experiment` that is exported, with its exported
        measurement (``symtdc codegen`` fills the controller's export default,
        :attr:`symtdc.controllers.ControllerSpec.measurement`).
    resolved
        Its :meth:`~symtdc.experiment.Experiment.resolve`, to skip doing it again.
    gains
        Gains to check instead of the resolved ones (``symtdc tune``'s tuned gains).
    cache
        Cache folder of the compiled loop (default: ``$SYMTDC_CACHE_DIR`` or the
        platform's).
    compiled
        Run the closed loop compiled; ``None``: when the integrator is ``rk`` and gcc
        is on PATH.

    Returns
    -------
    GateReport
        Every check that applies, and the wall time.
    """
    t0 = time.perf_counter()
    res = resolved if resolved is not None else experiment.resolve()
    if gains is not None:
        res = dataclasses.replace(res, gains=gains)
    runs: list[Any] = [lambda: _closed_loop(experiment, res, cache, compiled)]
    if res.observer is not None:
        runs.append(lambda: _lemma1(res))
    if "Mbar" in res.gains.layout().names:
        runs.append(lambda: _lemma2(res))
    checks = []
    for run in runs:
        t = time.perf_counter()
        c = run()
        seconds = {"seconds": time.perf_counter() - t}
        checks.append(dataclasses.replace(c, details=c.details | seconds))
    return GateReport(tuple(checks), scenario_of(experiment, res), time.perf_counter() - t0)


def _closed_loop(experiment: Any, res: Any, cache: str | None, compiled: bool | None) -> GateCheck:
    from symtdc.toolchain import have_tool

    st = res.settings
    if compiled is None:
        compiled = st.compiled or (st.integrator.name == "rk" and have_tool("gcc"))
    if compiled != st.compiled:
        settings = dataclasses.replace(st, compiled=compiled)
        res = dataclasses.replace(res, settings=settings)
        experiment = dataclasses.replace(
            experiment, settings=dataclasses.replace(experiment.settings, compiled=compiled)
        )
    what = (
        f"host closed loop ({experiment.controller}, {res.velocity} velocity, "
        f"{experiment.measurement}, h = {st.h:g} s, d = {experiment.delay_steps}, "
        f"{st.time:g} s, {'compiled' if compiled else 'CasADi'})"
    )
    diverged_at = None
    try:
        result = experiment.run(cache=cache, resolved=res)
    except DivergenceError as exc:
        result, diverged_at = exc.result, float(exc.time)
    e_max = [float(x) for x in result.metrics["e_abs_max"]]
    details = {
        "time": st.time,
        "diverged_at": diverged_at,
        "e_abs_max": e_max,
        "tau_abs_max": [float(x) for x in result.metrics["tau_abs_max"]],
        "compiled": bool(compiled),
    }
    if diverged_at is not None:
        line = f"host closed loop diverged at t = {diverged_at:.6g} s"
        return GateCheck("closed loop", False, f"{what}: diverged at t = {diverged_at:.6g} s",
                         (line,), details)  # fmt: skip
    errs = ", ".join(f"{x:.4g}" for x in e_max)
    return GateCheck("closed loop", True, f"{what}: bounded, e_abs_max {errs} rad", (), details)


def _lemma1(res: Any) -> GateCheck:
    from symtdc.lmi import SolverError
    from symtdc.lmi.run_check import run_lemma1

    check = run_lemma1(res)
    what = f"Lemma 1, conditions 1-5 ({check.sampling.label()}, Cbar = {check.cbar:.6g})"
    try:
        rep = check(res.gains)
    except (SolverError, ValueError) as exc:
        line = f"Lemma 1 not decided (solver failure: {exc})"
        return GateCheck("Lemma 1", False, f"{what}: not decided", (line,), {"rule": check.rule})
    failures = tuple(  # the head of each expression: "sampled-data", "k1 - R = eta > 0"
        f"Lemma 1 condition {c.name} ({re.split(r'[:,(]', c.expression)[0].strip()}) fails: "
        f"{c.detail}"
        for c in rep.conditions
        if not c.holds
    )
    verdict = (
        "holds"
        if rep.holds
        else "fails: " + ", ".join(f"condition {c.name}" for c in rep.conditions if not c.holds)
    )
    details = {
        "rule": check.rule,
        "conditions": [
            {
                "name": c.name,
                "holds": c.holds,
                "margin": plain(c.margin, finite=True),
                "detail": c.detail,
            }
            for c in rep.conditions
        ],
    }
    return GateCheck("Lemma 1", rep.holds, f"{what}: {verdict}", failures, details)


def _lemma2(res: Any) -> GateCheck:
    rep = run_lemma2(res)
    details = {"worst_norm": rep.worst.norm, "margin": rep.margin, "Mbar": list(rep.Mbar)}
    line = rep.summary()
    return GateCheck("Lemma 2", rep.holds, line, () if rep.holds else (line,), details)


def final_check(
    experiment: Any, resolved: Any, gains: Any, cache: str | None = None
) -> dict[str, Any]:
    """The release gate on the gains ``symtdc tune`` found (:func:`release_gate`: the
    host closed loop, Lemma 1's five conditions with an observer, Lemma 2 with M̄) as
    plain JSON, final_check.json: ``gate`` (verdict, failures, scenario, time) and one
    entry per check (``closed_loop``, ``lmi_check``, ``tde_check``)."""
    gate = release_gate(experiment, resolved, gains=gains, cache=cache)
    out: dict[str, Any] = {"gate": gate.as_dict() | {"lines": gate.lines()}}
    for key, name in (("closed_loop", "closed loop"), ("lmi_check", "Lemma 1"),
                      ("tde_check", "Lemma 2")):  # fmt: skip
        check = gate.check(name)
        if check is not None:
            out[key] = check.as_dict()
    return out
