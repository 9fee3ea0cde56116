"""The value-keyed memo, the template renderer and the command line's log format."""

from __future__ import annotations

import logging
import threading

import pytest

from symtdc import memo, toolchain
from symtdc.cli import main as cli_main


def test_memo_builds_once_per_key_and_evicts_least_recent() -> None:
    m: memo.Memo[int] = memo.Memo("t", maxsize=2)
    calls: list[str] = []

    def build(k: str) -> int:
        calls.append(k)
        return len(calls)

    assert m.get("a", lambda: build("a")) == 1
    assert m.get("a", lambda: build("a")) == 1  # hit: not built again
    m.get("b", lambda: build("b"))
    m.get("a", lambda: build("a"))  # a is now the most recent
    m.get("c", lambda: build("c"))  # evicts b, not a
    assert "a" in m and "c" in m and "b" not in m
    assert calls == ["a", "b", "c"]
    memo.clear_all()
    assert len(m) == 0
    with pytest.raises(ValueError, match="maxsize"):
        memo.Memo("bad", maxsize=0)


def test_memo_equal_values_share_an_entry_and_threads_keep_one() -> None:
    m: memo.Memo[object] = memo.Memo("t2", maxsize=4)
    first = m.get(("step", 2, 1e-3), object)
    assert m.get(("step", 2, 0.001), object) is first  # equal values, one entry
    got: list[object] = []
    ts = [threading.Thread(target=lambda: got.append(m.get("k", object))) for _ in range(8)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len({id(g) for g in got}) == 1


def test_templates_are_strict_and_byte_exact(tmp_path, monkeypatch) -> None:
    import jinja2

    root = tmp_path / "pkg_tpl"
    (root / toolchain.FOLDER).mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / toolchain.FOLDER / "t.c.j2").write_text(
        "int n = {{ n }};\n{% for x in xs %}\nf({{ x }});\n{% endfor %}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    toolchain.environment.cache_clear()
    assert toolchain.render("pkg_tpl", "t.c.j2", n=3, xs=[1, 2]) == "int n = 3;\nf(1);\nf(2);\n"
    with pytest.raises(jinja2.UndefinedError):
        toolchain.render("pkg_tpl", "t.c.j2", n=3)  # xs missing: an error, not empty
    toolchain.environment.cache_clear()


@pytest.fixture
def restore_symtdc_logger():
    root = logging.getLogger(cli_main.ROOT)
    saved = (list(root.handlers), root.level, root.propagate)
    yield
    root.handlers[:], root.level, root.propagate = saved[0], saved[1], saved[2]


def test_cli_log_lines_are_stamped_and_quiet_keeps_warnings(capsys, restore_symtdc_logger) -> None:
    log = logging.getLogger("symtdc.some.module")
    cli_main.configure(quiet=False)
    log.info("building")
    err = capsys.readouterr().err
    assert err.startswith("[") and " s] building" in err
    cli_main.configure(quiet=True)
    log.info("hidden")
    log.warning("shown")
    assert capsys.readouterr().err.strip().endswith("shown")
    # configure twice: one handler of ours (pytest adds its capture handlers to every
    # logger that does not propagate, as symtdc's does once configured)
    handlers = logging.getLogger("symtdc").handlers
    ours = [h for h in handlers if type(h).__module__ == cli_main.__name__]
    assert len(ours) == 1
