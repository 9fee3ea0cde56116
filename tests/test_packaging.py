"""One installed namespace (docs/architecture.md): what pip installs, and who imports whom.

The folders ``lmi/`` and ``codegen/`` install as ``symtdc.lmi`` and ``symtdc.codegen``;
the command line (``symtdc/cli/``) is the only code that imports every part, and the
core of ``symtdc`` never imports up into ``lmi`` or ``codegen``.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: folder of each installed package root
ROOTS = {"symtdc": ROOT / "symtdc", "symtdc.lmi": ROOT / "lmi", "symtdc.codegen": ROOT / "codegen"}


def _declared() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _package_folders() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for name, folder in ROOTS.items():
        for init in folder.rglob("__init__.py"):
            rel = init.parent.relative_to(folder).parts
            found[".".join((name, *rel))] = init.parent
    return found


def _module_name(path: Path) -> str:
    for name, folder in sorted(ROOTS.items(), key=lambda kv: -len(kv[0])):
        if path.is_relative_to(folder):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            return ".".join((name, *parts))
    raise AssertionError(path)


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at any depth (lazy imports inside functions too)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{alias.name}" for alias in node.names)
    return out


def _sources() -> dict[str, set[str]]:
    return {
        _module_name(path): _imports(path)
        for folder in ROOTS.values()
        for path in folder.rglob("*.py")
    }


def test_declared_packages_are_the_folders() -> None:
    declared = _declared()
    assert sorted(declared["packages"]) == sorted(_package_folders())
    assert declared["package-dir"] == {
        name: str(folder.relative_to(ROOT)) for name, folder in ROOTS.items()
    }


def _under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_only_the_command_line_imports_the_command_line() -> None:
    offenders = {
        module: sorted(m for m in imported if _under(m, "symtdc.cli"))
        for module, imported in _sources().items()
        if not _under(module, "symtdc.cli")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


#: the two exceptions (docs/architecture.md), each loaded inside the function that needs
#: it: a MuJoCo run's controller is the compiled RealtimeController, and the paper's tuned
#: gains (``paper --tuned``) are searched under Lemma 1's constraint
TOOL_USERS: dict[str, tuple[str, ...]] = {
    "symtdc.simulation.mujoco_experiment": ("symtdc.realtime",),
    "symtdc.reproduction.tuned": ("symtdc.lmi.run_check",),
}


def test_the_core_does_not_import_lmi_or_codegen() -> None:
    # symtdc.realtime is a tool beside symtdc.codegen: it imports codegen's C
    upward = ("symtdc.lmi", "symtdc.codegen", "symtdc.realtime", "symtdc.cli")
    offenders = {
        module: sorted(
            m
            for m in imported
            if any(_under(m, u) for u in upward)
            and not any(_under(m, a) for a in TOOL_USERS.get(module, ()))
        )
        for module, imported in _sources().items()
        if not any(_under(module, u) for u in upward)
    }
    assert {k: v for k, v in offenders.items() if v} == {}
    # and the exception loads it lazily: importing the module does not import realtime
    code = (
        "import sys, symtdc.simulation.mujoco_experiment; "
        "print('symtdc.realtime' in sys.modules, 'symtdc.codegen' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"


def test_no_top_level_lmi_or_codegen_imports() -> None:
    stale = {
        module: sorted(m for m in imported if m.split(".")[0] in ("lmi", "codegen"))
        for module, imported in _sources().items()
    }
    assert {k: v for k, v in stale.items() if v} == {}


@pytest.mark.slow
def test_wheel_installs_symtdc_alone(tmp_path: Path) -> None:
    """A built wheel holds the one top-level package ``symtdc``, with the C templates."""
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("symtdc-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"symtdc"}
    assert "symtdc/lmi/check.py" in names
    assert "symtdc/codegen/c/portable_math.c" in names
    assert "symtdc/realtime/binding.c" in names  # compiled on the user's machine
    assert "symtdc/cli/main.py" in names


def test_the_top_level_exports_load_on_first_use() -> None:
    # symtdc/__init__ is lazy (PEP 562): every name of __all__ resolves, from the module
    # the table names, and importing the package alone loads neither numpy nor CasADi
    import symtdc

    assert set(symtdc.__all__) == {*symtdc._EXPORTS, "__version__"}
    for name, module in symtdc._EXPORTS.items():
        assert getattr(symtdc, name) is getattr(importlib.import_module(module), name)
    code = "import sys, symtdc; print(sorted(m for m in ('numpy', 'casadi') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        symtdc.nope  # noqa: B018
