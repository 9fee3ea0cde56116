"""Default search spaces of ``symtdc tune``, per controller (used when --free is not given).

Bounds span the gains' useful decades on the paper's arm; M̄ up to 1 reaches past Lemma 2's
limit, so the constraint, not the bound, decides. The velocity-free control's start
member has a certified observer (``symtdc lmi design --T 10,10 --eta-min 0.01``,
docs/lmi.md): the paper's observer gains fail Lemma 1, and a feasible start member lets
the search begin inside the feasible set.
"""

from __future__ import annotations

from typing import Any

#: controller -> (free gains NAME=LO:HI, start values)
DEFAULT_SPACES: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "tdc": (("Mbar=0.005:1", "KP=1:2000", "KD=1:500"), {}),
    "agsm": (("Mbar=0.005:1", "KS=0.5:100", "beta=1:500", "alpha=0.1:1000"), {}),
    "velocity-free": (
        (
            "Mbar=0.005:1",
            "KS=0.5:100",
            "beta=1:500",
            "T=1:100",
            "L1=1:1000",
            "L2=1:10000",
            "k1=0.01:100",
        ),
        {"T": 10.0, "L1": 10.32, "L2": 26.66, "k1": 0.27},
    ),
}
