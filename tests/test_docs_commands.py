"""Every command in the fenced ``sh`` blocks of README.md and docs/*.md, run as a user runs it.

Each block runs in a fresh temporary folder, line after line (a block is one session:
a file one line writes, the next may read), each line a ``bash -c`` subprocess with the
relative paths exactly as written. The folder is laid out like a clone after the README's
install: ``.venv`` is this test's virtual environment (so ``.venv/bin/symtdc`` and
``.venv/bin/python`` are the installed ones), and ``examples/`` is a copy of the
repository's; the venv's ``bin`` is first on PATH, as after
``source .venv/bin/activate``. A line must end with the exit code its block states, and
never with a traceback.

What a block states, in a marker comment right before it (lines of one comment, or
several comments)::

    <!-- doc-test: exit 3 -->                      every line of the block exits 3
    <!-- doc-test: replace --time 3600 => --time 2 -->   shorter settings (the text must occur)
    <!-- doc-test: file mc.json -->                (before a non-sh block) its text is written
                                                   as mc.json in every folder of that page
    <!-- doc-test: copy tests/data/x.urdf my.urdf -->  a repository file the command reads,
                                                   placed as a user's own file would be

A trailing comment ``# ... exit N`` sets one line's exit code (also on a comment line
right below the command). ``{dask_scheduler}`` in a
replacement is the address of a local Dask cluster started for the test. A command added
to the docs is tested by itself; a marker whose text no longer occurs fails the test.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKER = re.compile(r"<!--\s*doc-test:?(.*?)-->", re.S)
FENCE = re.compile(r"^```(\S*)\s*$")
LINE_EXIT = re.compile(r"#.*\bexit (\d+)\b")
COPIED = ("examples",)
TIMEOUT = 900

pytestmark = pytest.mark.slow


@dataclass(frozen=True)
class Command:
    """One line of a block: as written, as run, and the exit code it must give."""

    written: str
    run: str
    exit: int


@dataclass
class Block:
    """A fenced ``sh`` block and what its markers say."""

    page: Path
    line: int
    commands: list[Command] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)
    copies: dict[str, str] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def _directives(pending: list[str]) -> list[tuple[str, str]]:
    out = []
    for comment in pending:
        for raw in comment.splitlines():
            text = raw.strip()
            if text:
                word, _, rest = text.partition(" ")
                out.append((word, rest.strip()))
    return out


def _block(page: Path, start: int, lines: list[str], directives: list[tuple[str, str]]) -> Block:
    block = Block(page, start)
    default_exit, replaces = 0, []
    for word, rest in directives:
        if word == "exit":
            default_exit = int(rest)
        elif word == "replace":
            old, sep, new = rest.partition(" =>")
            assert sep and old, f"{block.id}: marker 'replace OLD => NEW', got {rest!r}"
            replaces.append((old.strip(), new.strip()))
        elif word == "copy":
            src, _, dest = rest.partition(" ")
            assert (ROOT / src).is_file(), f"{block.id}: copy: no file {src} in the repository"
            block.copies[dest.strip() or Path(src).name] = src
        else:
            raise AssertionError(f"{block.id}: unknown doc-test directive {word!r}")
    used = set()
    after_command = False
    joined: list[str] = []
    for text in lines:  # a line ending in a backslash continues on the next
        if joined and joined[-1].rstrip().endswith("\\"):
            joined[-1] = joined[-1].rstrip()[:-1].rstrip() + " " + text.strip()
        else:
            joined.append(text)
    for text in joined:
        stripped = text.strip()
        if not stripped or stripped.startswith("#"):
            m = LINE_EXIT.search(stripped)
            if m and after_command:  # a comment line continuing the command above
                last = block.commands[-1]
                block.commands[-1] = Command(last.written, last.run, int(m.group(1)))
            after_command = after_command and bool(stripped)
            continue
        after_command = True
        run = stripped
        for old, new in replaces:
            if old in run:
                run = run.replace(old, new)
                used.add(old)
        m = LINE_EXIT.search(stripped)
        block.commands.append(Command(stripped, run, int(m.group(1)) if m else default_exit))
    stale = [old for old, _ in replaces if old not in used]
    assert not stale, f"{block.id}: marker text {stale} occurs in no line of the block"
    return block


def collect(pages: list[Path] = PAGES) -> list[Block]:
    """The ``sh`` blocks of ``pages`` with their commands, exit codes and files."""
    blocks: list[Block] = []
    for page in pages:
        text = page.read_text()
        page_blocks: list[Block] = []
        files: dict[str, str] = {}
        pending: list[str] = []
        lines = text.splitlines()
        i = 0
        while i < len(lines):
            stripped = lines[i].strip()
            if stripped.startswith("<!--"):
                j = i
                while "-->" not in lines[j]:
                    j += 1
                comment = "\n".join(lines[i : j + 1])
                m = MARKER.search(comment)
                if m:
                    pending.append(m.group(1))
                i = j + 1
                continue
            fence = FENCE.match(stripped)
            if fence:
                j = i + 1
                while not lines[j].strip().startswith("```"):
                    j += 1
                body = lines[i + 1 : j]
                directives = _directives(pending)
                if fence.group(1) == "sh":
                    page_blocks.append(_block(page, i + 1, body, directives))
                else:
                    for word, rest in directives:
                        assert word == "file", f"{page.name}:{i + 1}: only 'file' fits here"
                        files[rest] = "\n".join(body) + "\n"
                pending = []
                i = j + 1
                continue
            if stripped:
                pending = []
            i += 1
        for b in page_blocks:
            b.files = dict(files)
        blocks += page_blocks
    return blocks


BLOCKS = collect()


def test_every_page_with_commands_is_collected():
    """The collector sees the blocks (a broken parser would pass every test vacuously)."""
    pages = {b.page.name for b in BLOCKS}
    assert {"README.md", "codegen.md", "lmi.md", "sweeps.md", "robots.md"} <= pages
    assert sum(len(b.commands) for b in BLOCKS) >= 30


def test_docs_run_python_from_the_venv():
    """A bare ``python`` after the README's install is the system's, without symtdc."""
    for b in BLOCKS:
        for c in b.commands:
            assert not re.match(r"(python3?)\s", c.written) or "-m venv" in c.written, (
                f"{b.id}: {c.written!r}: write .venv/bin/python"
            )
    assert "source .venv/bin/activate" in (ROOT / "README.md").read_text()


@pytest.fixture(scope="module")
def dask_scheduler():
    """Address of a local Dask cluster, started on first use."""
    state: dict[str, object] = {}

    def address() -> str:
        if "cluster" not in state:
            from distributed import LocalCluster

            state["cluster"] = LocalCluster(
                n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
            )
        return state["cluster"].scheduler_address  # type: ignore[attr-defined]

    yield address
    if "cluster" in state:
        state["cluster"].close()  # type: ignore[attr-defined]


def _folder(tmp: Path, block: Block) -> dict[str, str]:
    os.symlink(sys.prefix, tmp / ".venv")
    for name in COPIED:
        shutil.copytree(ROOT / name, tmp / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name, text in block.files.items():
        (tmp / name).write_text(text)
    for dest, src in block.copies.items():
        shutil.copyfile(ROOT / src, tmp / dest)
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = sys.prefix
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_documented_commands_exit_as_stated(block, tmp_path, dask_scheduler):
    """Each line in its own session, output to files (a line may start a daemon with
    ``&``, as the Dask section does); every session is ended when the block is done."""
    env = _folder(tmp_path, block)
    sessions: list[int] = []
    try:
        for k, c in enumerate(block.commands):
            run = c.run.replace("{dask_scheduler}", dask_scheduler()) if "{dask" in c.run else c.run
            out, err = tmp_path / f".line{k}.out", tmp_path / f".line{k}.err"
            with out.open("w") as fo, err.open("w") as fe:
                proc = subprocess.Popen(
                    ["bash", "-c", run], cwd=tmp_path, env=env, stdout=fo, stderr=fe,
                    start_new_session=True,
                )  # fmt: skip
                sessions.append(proc.pid)
                code = proc.wait(timeout=TIMEOUT)
            stdout, stderr = out.read_text(), err.read_text()
            where = f"{block.id}: {c.written!r}" + (
                f" (run as {run!r})" if run != c.written else ""
            )
            assert code == c.exit, (
                f"{where}: exit {code}, the docs say {c.exit}\n{stdout[-2000:]}\n{stderr[-3000:]}"
            )
            assert "Traceback" not in stderr, f"{where}: traceback\n{stderr[-3000:]}"
    finally:
        for pid in sessions:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGTERM)
