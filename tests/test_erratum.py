"""The comparison controller's misprinted M̄: the evidence behind the erratum."""

from __future__ import annotations

import numpy as np
import pytest

from symtdc.controllers import AGSMGains, default_gains
from symtdc.reproduction import erratum
from symtdc.reproduction.paper_values import TABLE1, TITLES


@pytest.fixture(scope="module")
def evidence() -> dict[str, erratum.Evidence]:
    return {e.label: e for e in erratum.evidence(time_s=10.0)}


def test_printed_mbar_fails_lemma2_and_diverges(evidence) -> None:  # type: ignore[no-untyped-def]
    p = evidence["as printed"]
    # M̄2 = 0.9 > 2 M22 = 0.64: the TDE loop is unstable on the whole path
    assert p.lemma2_worst > 2.0 and not p.runs and p.status.startswith("diverged at t = 0.009")


def test_decimal_slip_runs_with_the_papers_shape_and_row(evidence) -> None:  # type: ignore[no-untyped-def]
    a = evidence[erratum.ADOPTED]
    assert a.Mbar == (0.1, 0.09) and a.lemma2_worst < 1.0 and a.lemma2_worst_lagrange < 1.0
    assert a.shape_ok
    paper = [0.1187, 0.0661]  # Table 1, AGSM row, as printed (typed here, not TABLE1)
    # within 10 % of Table 1 on both joints; distance is recomputed here by hand
    rel = [abs(e / p - 1) for e, p in zip(a.e_max, paper, strict=True)]
    assert max(rel) == pytest.approx(a.distance) and a.distance < 0.10


def test_only_the_two_decimal_slip_readings_have_the_shape(evidence) -> None:  # type: ignore[no-untyped-def]
    assert sorted(k for k, e in evidence.items() if e.shape_ok) == [
        "decimal slip",
        "swapped + slip",
    ]


def test_the_scale_that_best_fits_table1_is_a_tenth() -> None:
    scan = erratum.scale_scan(np.array([0.04, 0.07, 0.1, 0.13, 0.2, 0.4]))
    assert all(status == "ok" for _, status, _ in scan)
    best = min(scan, key=lambda x: x[2])
    assert best[0] == pytest.approx(0.1) and best[2] < 0.10


def test_erratum_is_the_default_and_the_printed_gains_remain() -> None:
    assert default_gains("agsm", 2).values()["Mbar"] == (0.1, 0.09)
    printed = AGSMGains.printed()
    assert printed.Mbar == (1.0, 0.9)
    assert AGSMGains.paper().replace(Mbar=(1.0, 0.9)) == printed


#: Table 1 of the paper, e_r = |e|min – |e|max (rad) per joint, typed from the paper here
#: (an independent copy: symtdc's TABLE1 is compared with it, not with itself)
PAPER_TABLE1 = {
    "Conventional TDC": ((0.0, 0.3133), (0.0, 0.0790)),
    "Adaptive gain sliding mode TDC": ((0.0, 0.1187), (0.0, 0.0661)),
    "Proposed control": ((0.0, 0.03394), (0.0, 0.02913)),
}


def test_table1_holds_the_papers_numbers() -> None:
    assert {TITLES[k]: v for k, v in TABLE1.items()} == PAPER_TABLE1


def test_the_docs_quote_table1_as_printed() -> None:
    from pathlib import Path

    docs = Path(__file__).parent.parent / "docs"
    models = (docs / "models.md").read_text()
    assert "| e_r1 (rad) | 0–0.3133 |" in models and "| e_r2 (rad) | 0–0.0790 |" in models
    assert "distance to Table 1 (0.1187, 0.0661)" in (docs / "choices.md").read_text()
