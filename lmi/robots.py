"""The observer gains of a URDF arm's default scenario (docs/robots.md): ``lmi design``
for n joints as the scenario rule takes it (:mod:`symtdc.models.urdf.scenario`)."""

from __future__ import annotations

from typing import Any

from symtdc.errors import ParameterError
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

    def r4(x: tuple[float, ...]) -> tuple[float, ...]:
        return tuple(float(f"{v:.4g}") for v in x)

    return {"T": r4(g.T), "L1": r4(g.L1), "L2": r4(g.L2), "k1": math.ceil(g.k1 * 1e4) / 1e4}


__all__ = ["design_observer"]
