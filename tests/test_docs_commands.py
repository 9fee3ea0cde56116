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
    <!-- doc-test: substitute HOST:8786 => {dask_scheduler} -->  a placeholder the user fills
                                                   in, or an install the test has done
    <!-- doc-test: file mc.json -->                (before a non-sh block) its text is written
                                                   as mc.json in every folder of that page
    <!-- doc-test: copy tests/data/x.urdf my.urdf -->  a repository file the command reads,
                                                   placed as a user's own file would be

Shortened and full runs. ``replace`` shortens a command for the default suite only: a
block with a ``replace`` is tested twice, shortened (default suite) and as written (marker
``slow``, the full documented commands, which CI runs in its second pass: ``.ci/run``).
``substitute`` holds in both runs; it is for what cannot run as written (a placeholder
address, ``pip install`` of what the test's environment already has) and for the README's
test command, which ``.ci/run`` runs literally (a test below checks that it does). A block
that makes its own virtual environment (``-m venv``) runs, in its full form, in a fresh
copy of the repository with no ``.venv``, exactly as a newcomer types it.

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



@dataclass(frozen=True)
class Command:
    """One line of a block: as written, as run, and the exit code it must give."""

    written: str
    run: str
    exit: int
    full: str = ""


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

    @property
    def shortened(self) -> bool:
        """True when a ``replace`` marker changed a line: the full form is tested too."""
        return any(c.run != c.full for c in self.commands)

    def as_written(self) -> Block:
        """The block with only its ``substitute`` markers applied (the full run)."""
        full = [Command(c.written, c.full, c.exit, c.full) for c in self.commands]
        return Block(self.page, self.line, full, dict(self.files), dict(self.copies))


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
    default_exit, replaces, substitutes = 0, [], []
    for word, rest in directives:
        if word == "exit":
            default_exit = int(rest)
        elif word in ("replace", "substitute"):
            old, sep, new = rest.partition(" =>")
            assert sep and old, f"{block.id}: marker '{word} OLD => NEW', got {rest!r}"
            (replaces if word == "replace" else substitutes).append((old.strip(), new.strip()))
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
                block.commands[-1] = Command(last.written, last.run, int(m.group(1)), last.full)
            after_command = after_command and bool(stripped)
            continue
        after_command = True
        full = stripped
        for old, new in substitutes:
            if old in full:
                full = full.replace(old, new)
                used.add(old)
        run = full
        for old, new in replaces:
            if old in run:
                run = run.replace(old, new)
                used.add(old)
        m = LINE_EXIT.search(stripped)
        code = int(m.group(1)) if m else default_exit
        block.commands.append(Command(stripped, run, code, full))
    stale = [old for old, _ in [*replaces, *substitutes] if old not in used]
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
# every block as the default suite runs it, and the shortened ones also as written (slow)
RUNS = [pytest.param(b, id=b.id) for b in BLOCKS] + [
    pytest.param(b.as_written(), id=f"{b.id}:full", marks=pytest.mark.slow)
    for b in BLOCKS
    if b.shortened
]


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


def test_ci_runs_the_readme_test_command_as_written():
    """The README's test command is ``substitute``d in this suite (it would run the suite
    inside itself), so ``.ci/run`` must run it literally, on a line of its own."""
    readme = next(
        b for b in BLOCKS if b.page.name == "README.md" and "pytest" in b.commands[0].written
    )
    command = readme.commands[0].written
    assert "-m venv" in command and command != readme.commands[0].run
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert command in [line.strip() for line in ci], f".ci/run does not run {command!r} as written"


def test_a_shortened_block_is_also_run_as_written():
    """Every ``replace`` has a full twin, marked slow (CI's second pass), with no replacement."""
    full = {p.id: p.values[0] for p in RUNS if p.id.endswith(":full")}
    assert full, "no documented command is shortened: the full pass would test nothing"
    for b in BLOCKS:
        if b.shortened:
            twin = full[f"{b.id}:full"]
            assert [c.run for c in twin.commands] == [c.full for c in b.commands]
            assert any(c.run != c.full for c in b.commands)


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


def _repository_copy(tmp: Path) -> None:
    """The repository's tracked files in ``tmp``, as a fresh clone has them."""
    listed = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=False
    )
    names = [n for n in listed.stdout.decode().split("\0") if n] if listed.returncode == 0 else []
    if not names:  # not a git checkout (an unpacked archive): everything but the build debris
        shutil.copytree(
            ROOT, tmp, dirs_exist_ok=True,
            ignore=shutil.ignore_patterns(".venv", ".git", "out", "__pycache__", "*.egg-info"),
        )  # fmt: skip
        return
    for name in names:
        src = ROOT / name
        if src.is_file():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, tmp / name)


def _makes_venv(block: Block) -> bool:
    return any("-m venv" in c.run for c in block.commands)


def _folder(tmp: Path, block: Block) -> dict[str, str]:
    if _makes_venv(block):  # its own environment, in a clone: nothing of ours in the way
        _repository_copy(tmp)
    else:
        os.symlink(sys.prefix, tmp / ".venv")
        for name in COPIED:
            shutil.copytree(ROOT / name, tmp / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name, text in block.files.items():
        (tmp / name).write_text(text)
    for dest, src in block.copies.items():
        shutil.copyfile(ROOT / src, tmp / dest)
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    if _makes_venv(block):  # the system's python3, as on a fresh machine
        env.pop("VIRTUAL_ENV", None)
        ours = str(Path(sys.executable).parent)
        env["PATH"] = os.pathsep.join(d for d in env.get("PATH", "").split(os.pathsep) if d != ours)
        return env
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = sys.prefix
    return env


@pytest.mark.parametrize("block", RUNS)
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
