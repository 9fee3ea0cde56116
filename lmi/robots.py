"""A URDF arm's certificates (docs/robots.md): the observer gains of its default scenario
(``lmi design`` for n joints as the scenario rule takes it,
:mod:`symtdc.models.urdf.scenario`), and the certificates ``simulate --robot`` prints for a
run: Lemma 2 on the reference, Lemma 1 for the observer, the sampled TDE loop."""

from __future__ import annotations

from typing import Any

from symtdc.errors import ParameterError
from symtdc.lmi.check import check_lemma1
from symtdc.lmi.sampling import Sampling
from symtdc.models.urdf.scenario import SUBSTEPS, H


def design_observer(n: int, solver: str = "CLARABEL") -> dict[str, Any]:
    """The scenario's observer gains for n joints: T, L1, L2, k1 as ``symtdc lmi design
    --links n`` finds them (C̄ = 0, h = 1 ms, one substep, T searched), rounded to 4
    significant digits, k1 up to 1e-4 (:data:`symtdc.models.urdf.scenario.OBSERVER_BY_N`
    holds the results)."""
    import math

    from symtdc.controllers.observer import ObserverGains
    from symtdc.lmi.design import DesignSpec, design_gains

    res = design_gains(
        ObserverGains.default(n), DesignSpec(lipschitz=0.0, h=H, substeps=SUBSTEPS),
        search_T=True, solver=solver,
    )  # fmt: skip
    if not res.ok or res.gains is None:
        raise ParameterError(f"observer design for n = {n}: no gains pass Lemma 1")
    g = res.gains
    r4 = {k: tuple(float(f"{v:.4g}") for v in getattr(g, k)) for k in ("T", "L1", "L2")}
    return {**r4, "k1": math.ceil(g.k1 * 1e4) / 1e4}


def run_certificates(experiment: Any, resolved: Any) -> tuple[Any, Any, Any]:
    """M(q) on 400 steps of the reference (a URDF run), Lemma 1's report (five
    conditions, C̄ = 0; None on measured velocity) and the sampled TDE loop's
    (:mod:`symtdc.sampled_tde`) over the range of M(q)⁻¹M̄, for the run's own
    controller, gains and sensing."""
    from symtdc.lemma2 import trajectory_samples
    from symtdc.models.urdf.scenario import inertia_samples
    from symtdc.sampled_tde import check_loop, eig_range, one_joint_loops

    s, gains, velocity, observer = (
        resolved.settings, resolved.gains, resolved.velocity, resolved.observer,
    )  # fmt: skip
    _, Qt = trajectory_samples(resolved.reference, float(s.time), float(s.time) / 400)
    Ms = inertia_samples(resolved.model, Qt.T, resolved.params.pack())
    build: dict[str, Any] = {"velocity": velocity, "measurement": experiment.measurement}
    build.update(h=s.h, delay_steps=experiment.delay_steps)
    rep = None
    if velocity == "observer":
        rep = check_lemma1(gains.observer, 0.0, sampling=Sampling(s.h, observer.substeps))
        build["observer"] = observer
    loops = one_joint_loops(experiment.controller, gains, **build)
    lam = eig_range(Ms, gains.values()["Mbar"])
    return Ms, rep, check_loop(loops, lam, f"{velocity}/{experiment.measurement}")


def certificate_lines(experiment: Any, resolved: Any) -> list[str]:
    """The lines ``simulate`` prints for a URDF arm with M̄ (docs/robots.md): Lemma 2 on
    the reference (:func:`symtdc.models.urdf.scenario.lemma2_on`), then
    :func:`run_certificates`' Lemma 1 (for a run on the observer) and sampled TDE loop."""
    from symtdc.models.urdf.scenario import lemma2_line, lemma2_on

    s, Mbar = resolved.settings, resolved.gains.values()["Mbar"]
    bounds = lemma2_on(resolved.model, resolved.reference, s.time, Mbar, resolved.params.pack())
    lines = [lemma2_line(bounds)]
    _, rep, loop = run_certificates(experiment, resolved)
    if rep is not None:
        observer = resolved.observer
        verdict = "holds" if rep.holds else f"FAILS (conditions {list(rep.failing)})"
        lines.append(
            f"Lemma 1 for the observer (5 conditions, Cbar = 0 for F = {observer.F}, "
            f"h = {s.h:g} s, {observer.substeps} substep(s)): {verdict}"
        )
    return [*lines, loop.line()]

