"""docs/architecture.md, "One compiled run, stage by stage", is the walk the code runs:
``symtdc simulate --controller velocity-free --compiled``, run in-process under
``sys.setprofile``, calls functions of exactly the first-party modules the page lists,
as many as it states, in no more stages than the issue's budget."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from symtdc.cli.main import main
from symtdc.memo import clear_all

DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
SECTION = "## One compiled run, stage by stage"
#: the issue's budget (issue 22, "Done when")
MAX_MODULES, MAX_STAGES = 25, 9


def _section() -> str:
    text = DOC.read_text(encoding="utf-8")
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return text[start : end if end > 0 else None]


def _walked(args: list[str]) -> set[str]:
    """First-party modules whose functions run while ``main(args)`` runs (module-level
    import code left out)."""
    seen: set[str] = set()

    def profile(frame, event, arg):
        if event == "call" and frame.f_code.co_name != "<module>":
            name = frame.f_globals.get("__name__", "")
            if name == "symtdc" or name.startswith("symtdc."):
                seen.add(name)

    sys.setprofile(profile)
    try:
        assert main(args) == 0
    finally:
        sys.setprofile(None)
    return seen


@pytest.mark.toolchain
def test_the_documented_walk_is_the_one_the_code_runs(gcc, tmp_path, capsys):
    section = _section()
    rows = [line for line in section.splitlines() if re.match(r"\| \d+\. ", line)]
    listed = [m for row in rows for m in re.findall(r"`(symtdc(?:\.\w+)*)`", row.split("|")[3])]
    stated = re.search(r"\*\*(\d+)\*\* first-party modules in \*\*(\d+)\*\* stages", section)
    assert stated, "the section states its module and stage counts"
    modules, stages = int(stated[1]), int(stated[2])
    assert len(listed) == len(set(listed)), "each module is listed once, where first crossed"
    assert len(rows) == stages <= MAX_STAGES

    args = ["simulate", "--controller", "velocity-free", "--compiled", "--time", "0.5",
            "--cache-dir", str(tmp_path / "cache"), "--json", str(tmp_path / "r.json")]  # fmt: skip
    clear_all()  # nothing built before by another test: the first run of this command
    cold = _walked(args)
    assert cold == set(listed), (sorted(cold - set(listed)), sorted(set(listed) - cold))
    assert len(cold) == modules
    assert ("not met yet" in section) == (modules > MAX_MODULES)

    warm = re.search(r"crosses (\d+) modules", section)
    assert warm, "the section states the warm run's module count"
    clear_all()  # as a new process: the run record and the library come from the cache
    again = _walked(args)
    assert again < cold and len(again) == int(warm[1]), sorted(again)
    assert not {"symtdc.controllers.velocity_free", "symtdc.simulation.observed"} & again
    capsys.readouterr()
