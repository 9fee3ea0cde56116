"""docs/architecture.md, "One compiled run, stage by stage", is the walk the code runs:
``symtdc simulate --controller velocity-free --compiled``, run under ``sys.setprofile``
in a new process, calls functions of exactly the first-party modules the page lists,
as many as it states, in no more stages than the issue's budget. Code run while a module
is imported (its top level, class bodies and comprehensions there) is not a call of it."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
SECTION = "## One compiled run, stage by stage"
#: the issue's budget (issue 22, "Done when")
MAX_MODULES, MAX_STAGES = 25, 9


def _section() -> str:
    text = DOC.read_text(encoding="utf-8")
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return text[start : end if end > 0 else None]


#: run in a fresh process (as a user runs the command: no cache of an earlier call warm),
#: argv[1] the command's arguments as JSON; prints the walked modules as JSON
SCRIPT = """
import json, sys
from symtdc.cli.main import main

seen, calls = set(), set()

def importing(frame):
    # a module's top level (its class bodies, comprehensions, calls) on the stack: import
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") != "__main__":
            return True
        frame = frame.f_back
    return False

def profile(frame, event, arg):
    if event == "call" and frame.f_code.co_name != "<module>":
        name = frame.f_globals.get("__name__", "")
        if (name == "symtdc" or name.startswith("symtdc.")) and not importing(frame):
            seen.add(name)
            calls.add(name + "." + frame.f_code.co_name)

sys.setprofile(profile)
try:
    code = main(json.loads(sys.argv[1]))
finally:
    sys.setprofile(None)
print(json.dumps({"code": code, "modules": sorted(seen), "calls": sorted(calls)}))
"""


def _walked(args: list[str], cwd: Path) -> tuple[set[str], set[str]]:
    """First-party modules whose functions run while ``symtdc ARGS`` runs, in a new
    process (module-level import code left out), and those functions (``module.name``)."""
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(args)], capture_output=True, text=True,
        cwd=cwd, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    assert out["code"] == 0, proc.stderr[-3000:]
    return set(out["modules"]), set(out["calls"])


@pytest.mark.toolchain
def test_the_documented_walk_is_the_one_the_code_runs(gcc, tmp_path):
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
    cold, cold_calls = _walked(args, tmp_path)  # the first run: an empty cache
    assert cold == set(listed), (sorted(cold - set(listed)), sorted(set(listed) - cold))
    assert len(cold) == modules
    assert ("not met yet" in section) == (modules > MAX_MODULES)

    warm = re.search(r"crosses (\d+) modules", section)
    assert warm, "the section states the warm run's module count"
    again, again_calls = _walked(args, tmp_path)  # the run record and the library from the cache
    assert again < cold and len(again) == int(warm[1]), sorted(again)
    for built in (
        "symtdc.controllers.age.build_age",  # no controller built
        "symtdc.simulation.loop.observed_step",  # nor the observed step
    ):
        assert built in cold_calls and built not in again_calls
