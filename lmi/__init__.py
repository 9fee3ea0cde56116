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

#: public name -> defining module; imported on first use, so that ``import lmi.cli``
#: (done by ``symtdc --help``) does not load cvxpy
_EXPORTS: dict[str, str] = {
    "TOLERANCES": "symtdc.lmi.certificate",
    "Certificate": "symtdc.lmi.certificate",
    "Verification": "symtdc.lmi.certificate",
    "verify_certificate": "symtdc.lmi.certificate",
    "check_lemma1": "symtdc.lmi.check",
    "check_lemma2": "symtdc.lemma2",
    "Lemma2Report": "symtdc.lemma2",
    "DesignResult": "symtdc.lmi.design",
    "DesignSpec": "symtdc.lmi.design",
    "design_gains": "symtdc.lmi.design",
    "SolverError": "symtdc.lmi.errors",
    "load_observer_gains": "symtdc.gains_io",
    "LipschitzReport": "symtdc.lmi.lipschitz",
    "lipschitz_bound": "symtdc.lmi.lipschitz",
    "Condition": "symtdc.lmi.report",
    "Sampling": "symtdc.lmi.sampling",
    "SampledReport": "symtdc.lmi.sampled",
    "Lemma1Report": "symtdc.lmi.report",
    "DEFAULT_SOLVER": "symtdc.lmi.solvers",
    "SDP_SOLVERS": "symtdc.lmi.solvers",
    "available_solvers": "symtdc.lmi.solvers",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'lmi' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = sorted(_EXPORTS)
