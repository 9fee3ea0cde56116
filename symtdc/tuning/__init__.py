"""Certified gain tuning (``symtdc tune``): differential evolution under Lemma 1 and 2.

See :mod:`symtdc.tuning.tuner` for the method and docs/tuning.md for its use.
"""

from __future__ import annotations

from symtdc.tuning.evaluate import BACKENDS, Evaluator, Score, score_batch
from symtdc.tuning.objective import TERMS, Objective, parse_weights
from symtdc.tuning.space import FreeGain, SearchSpace, parse_free
from symtdc.tuning.tuner import (
    CONSTRAINTS,
    Lemma1Check,
    Record,
    TuneResult,
    TuneSpec,
    read_history,
    tune,
)

__all__ = [
    "BACKENDS",
    "CONSTRAINTS",
    "TERMS",
    "Evaluator",
    "FreeGain",
    "Lemma1Check",
    "Objective",
    "Record",
    "Score",
    "SearchSpace",
    "TuneResult",
    "TuneSpec",
    "parse_free",
    "parse_weights",
    "read_history",
    "score_batch",
    "tune",
]
