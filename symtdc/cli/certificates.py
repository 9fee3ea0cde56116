"""The certificates ``simulate`` prints for a URDF arm beside Lemma 2 (docs/robots.md):
Lemma 1 for a run on the observer, and the sampled TDE loop (:mod:`symtdc.sampled_tde`)."""

from __future__ import annotations

from typing import Any


def certificate_lines(
    controller: str,
    gains: Any,
    velocity: str,
    measurement: str,
    observer: Any,
    h: float,
    delay_steps: int,
    lam_range: tuple[float, float],
) -> list[str]:
    """Lemma 1 (five conditions, for a run on the observer) and the sampled TDE loop
    condition of the run's own controller, gains, sensing and M(q) range: the lines
    ``simulate`` prints beside Lemma 2's."""
    from symtdc.sampled_tde import check_loop, one_joint_loops

    lines = []
    build: dict[str, Any] = {"velocity": velocity, "measurement": measurement, "h": h}
    build["delay_steps"] = delay_steps
    if velocity == "observer":
        from symtdc.lmi import check_lemma1
        from symtdc.lmi.sampling import Sampling

        rep = check_lemma1(gains.observer, 0.0, sampling=Sampling(h, observer.substeps))
        verdict = "holds" if rep.holds else f"FAILS (conditions {list(rep.failing)})"
        lines.append(
            f"Lemma 1 for the observer (5 conditions, Cbar = 0 for F = {observer.F}, "
            f"h = {h:g} s, {observer.substeps} substep(s)): {verdict}"
        )
        build["observer"] = observer
    loops = one_joint_loops(controller, gains, **build)
    front = f"{velocity}/{measurement}"
    lines.append(check_loop(loops, lam_range, front).line())
    return lines


__all__ = ["certificate_lines"]
