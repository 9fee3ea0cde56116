"""The project cites only itself: no file points at reading notes outside the repository,
and every ``docs/<page>.md, "<section>"`` citation names a section that exists."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("symtdc", "lmi", "codegen", "tests", "docs", "examples", "benchmarks")
CITATION = re.compile(r'docs/([\w-]+\.md),\s+"([^"]+)"')


def _texts() -> dict[Path, str]:
    files = [ROOT / "README.md"]
    for folder in FOLDERS:
        files += [p for p in (ROOT / folder).rglob("*") if p.suffix in (".py", ".md")]
    return {p: p.read_text(encoding="utf-8") for p in files if p != Path(__file__).resolve()}


def _headings(page: Path) -> list[str]:
    out = []
    for line in page.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip()
            out.append(re.sub(r"^\d+\.\s+", "", title))  # "## 3. Convex forms"
    return out


def test_nothing_cites_notes_outside_the_repository():
    assert [str(p.relative_to(ROOT)) for p, t in _texts().items() if "NOTES.md" in t] == []


def test_every_section_citation_resolves():
    missing = []
    found = 0
    for path, text in _texts().items():
        flat = " ".join(text.split())  # a citation may wrap inside a docstring
        for page, section in CITATION.findall(flat):
            found += 1
            target = ROOT / "docs" / page
            if not target.is_file() or not any(h.startswith(section) for h in _headings(target)):
                missing.append(f"{path.relative_to(ROOT)}: docs/{page}, {section!r}")
    assert found > 10  # the pattern does find the citations
    assert missing == []
