"""Lemma 1 of the paper as convex programs: check, certificates, design, Lipschitz bounds.

- :func:`check_lemma1` decides the four conditions of eq. (23) for observer gains and C̄,
  on one certificate that minimises R (eq. (29)), re-verified in numpy; with a
  :class:`Sampling` also condition 5, the sampled-data condition of the observer that runs.
- :func:`check_lemma2` (from :mod:`symtdc.lemma2`) checks Lemma 2's TDE condition for M̄.
- :func:`lipschitz_bound` estimates C̄ for an F variant of the observer over a box.
- :func:`design_gains` finds L1, L2 (by Y = P L) and k1 (or χ) that satisfy all four.
- :func:`load_observer_gains` reads the ``"gains"`` of a ``symtdc lmi design --json`` file.

See docs/lmi.md for the derivations.
"""

from __future__ import annotations

import importlib
from typing import Any

#: defining module -> its public names, each imported on first use, so that ``import
#: lmi.cli`` (done by ``symtdc --help``) does not load cvxpy
_MODULES: dict[str, tuple[str, ...]] = {
    "symtdc.lmi.certificate": ("TOLERANCES", "Certificate", "Verification", "verify_certificate"),
    "symtdc.lmi.check": ("check_lemma1",),
    "symtdc.lemma2": ("check_lemma2", "Lemma2Report"),
    "symtdc.lmi.design": ("DesignResult", "DesignSpec", "design_gains"),
    "symtdc.lmi.errors": ("SolverError",),
    "symtdc.gains_io": ("load_observer_gains",),
    "symtdc.lmi.lipschitz": ("LipschitzReport", "lipschitz_bound"),
    "symtdc.lmi.report": ("Condition", "Lemma1Report"),
    "symtdc.lmi.sampling": ("Sampling",),
    "symtdc.lmi.sampled": ("SampledReport",),
    "symtdc.lmi.solvers": ("DEFAULT_SOLVER", "SDP_SOLVERS", "available_solvers"),
}
#: public name -> defining module
_EXPORTS = {name: module for module, names in _MODULES.items() for name in names}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'lmi' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = sorted(_EXPORTS)
