"""Native code for CasADi Functions, cached on disk.

A Function is generated as C by CasADi's code generator, compiled by gcc into a shared
library and loaded with ``casadi.external``. The library is cached, keyed by a SHA-256
of the serialized Function, the compiler, its version and flags, and the CasADi version:
anything that changes the code changes the key, and nothing else does. Gains,
parameters, initial states and references are inputs of the closed-loop step, so runs
that differ only in them share one library.

Each entry is a directory holding the C source, the library and a ``manifest.json`` with
the key and the library's own SHA-256. An entry whose manifest is missing or unreadable,
whose library hash does not match, or that fails to load is rebuilt, never used.

Location: ``$SYMTDC_CACHE_DIR`` if set, else the platform's cache directory
(``$XDG_CACHE_HOME/symtdc`` or ``~/.cache/symtdc`` on Linux, ``~/Library/Caches/symtdc``
on macOS, ``%LOCALAPPDATA%\\symtdc\\Cache`` on Windows), or the ``cache`` argument.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca

from symtdc.errors import SymtdcInputError, ToolchainNotFoundError
from symtdc.toolchain import find_tool


class CompilerError(RuntimeError):
    """The C compiler is missing or failed."""


@dataclass(frozen=True)
class CompilerOptions:
    """How generated C is compiled.

    Parameters
    ----------
    compiler
        C compiler on PATH.
    flags
        Optimisation flags (``-shared -fPIC`` are always added).
    """

    compiler: str = "gcc"
    flags: tuple[str, ...] = field(default=("-O3",))


@dataclass(frozen=True)
class CompiledFunction:
    """A loaded library and where it came from."""

    function: ca.Function
    key: str
    path: Path
    cache_hit: bool
    seconds: float


#: Options of CasADi's code generator for every cached library. ``static_aux`` and
#: ``inline_aux`` make its helpers (``casadi_sign``, ``casadi_fabs``, ...) ``static
#: inline``: exported from a ``-fPIC`` library they could be interposed, so gcc does not
#: inline them and each use is a call that spills registers (6.6 of 72.9 million
#: instructions of a 10 s velocity-free run, docs/performance.md). The arithmetic is the
#: same, so are the results.
CODEGEN_OPTIONS: dict[str, bool] = {"with_header": False, "static_aux": True, "inline_aux": True}

#: libraries loaded in this process, by (entry, key): the Function and its file name
_LOADED: dict[tuple[str, str], tuple[Any, str]] = {}


def _manifest(entry: Path) -> dict[str, str] | None:
    """The entry's manifest if it is readable and of the right shape, else None.

    Right shape: an object whose ``key``, ``library`` and ``library_sha256`` are strings,
    ``library`` a plain file name inside the entry. Anything else (valid JSON of another
    shape included) marks the entry corrupt, to be rebuilt.
    """
    try:
        manifest = json.loads((entry / "manifest.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(manifest, dict):
        return None
    fields = ("key", "library", "library_sha256")
    if not all(isinstance(manifest.get(f), str) for f in fields):
        return None
    lib = manifest["library"]
    if not lib or Path(lib).name != lib or lib in (".", ".."):
        return None
    return manifest


def _intact(entry: Path, key: str, library: str) -> bool:
    """The entry still holds the library this process loaded, unchanged on disk."""
    manifest = _manifest(entry)
    try:
        return (
            manifest is not None
            and manifest["key"] == key
            and manifest["library"] == library
            and _sha256(entry / library) == manifest["library_sha256"]
        )
    except OSError:
        return False


def default_cache_dir() -> Path:
    """The platform's cache directory for symtdc (module docstring)."""
    env = os.environ.get("SYMTDC_CACHE_DIR")
    if env:
        return Path(env)
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "symtdc"
    if sys.platform.startswith("win"):
        base = os.environ.get("LOCALAPPDATA", str(Path.home() / "AppData" / "Local"))
        return Path(base) / "symtdc" / "Cache"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "symtdc"


@functools.cache
def _compiler_version(compiler: str) -> str:
    import subprocess

    try:
        exe = find_tool(compiler)
    except ToolchainNotFoundError as exc:
        raise CompilerError(str(exc)) from None
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, check=False)
    return out.stdout.splitlines()[0] if out.stdout else exe


def cache_key(fn: ca.Function, options: CompilerOptions, extra_c: str = "") -> str:
    """SHA-256 of everything the compiled code depends on (``extra_c``: C added to it)."""
    h = hashlib.sha256()
    for part in (
        fn.serialize(),
        json.dumps(CODEGEN_OPTIONS, sort_keys=True),
        extra_c,
        options.compiler,
        _compiler_version(options.compiler),
        " ".join(options.flags),
        ca.__version__,
    ):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _publish(tmp: Path, entry: Path, manifest: dict[str, Any]) -> None:
    """Write ``manifest`` into the built folder ``tmp`` and make it the cache ``entry``
    (atomic: a concurrent reader sees the old or the new entry)."""
    import shutil

    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    if entry.exists():
        shutil.rmtree(entry)
    os.replace(tmp, entry)


def _library_name(name: str) -> str:
    return f"{name}.dll" if sys.platform.startswith("win") else f"{name}.so"


Loader = Callable[[str, Path], Any]


def _external(name: str, lib: Path) -> ca.Function:
    return ca.external(name, str(lib))


def _load(entry: Path, name: str, key: str, loader: Loader = _external) -> Any:
    """The cached library loaded by ``loader``, or None when absent, stale or corrupt."""
    manifest = _manifest(entry)
    if manifest is None or manifest["key"] != key:
        return None
    try:
        lib = entry / manifest["library"]
        if _sha256(lib) != manifest["library_sha256"]:
            return None
        return loader(name, lib)
    except (OSError, ValueError, RuntimeError):
        return None


def _build(
    fn: ca.Function, entry: Path, key: str, options: CompilerOptions, extra_c: str = ""
) -> None:
    import shutil  # the build's modules, imported only when a library is built
    import subprocess
    import tempfile
    import uuid

    name = fn.name()
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key[:12]}-", dir=entry.parent))
    except OSError as exc:
        raise SymtdcInputError(
            f"--cache-dir: cannot write into {str(entry.parent.parent)!r} ({exc.strerror}); "
            "choose a writable cache folder"
        ) from None
    try:
        cg = ca.CodeGenerator(f"{name}.c", CODEGEN_OPTIONS)
        cg.add(fn)
        cg.generate(str(tmp) + os.sep)
        if extra_c:
            with open(tmp / f"{name}.c", "a") as fh:
                fh.write("\n" + extra_c)
        # a fresh file name per build: the dynamic loader caches libraries by path, so a
        # rebuilt entry must not reuse the path of one already loaded in this process
        lib = tmp / _library_name(f"{name}-{uuid.uuid4().hex[:12]}")
        cmd = [
            options.compiler,
            *options.flags,
            "-shared",
            "-fPIC",
            f"{name}.c",
            "-o",
            lib.name,
            "-lm",
        ]
        res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise CompilerError(f"{' '.join(cmd)} failed:\n{res.stderr[-2000:]}")
        manifest = {
            "key": key,
            "function": name,
            "library": lib.name,
            "library_sha256": _sha256(lib),
            "compiler": _compiler_version(options.compiler),
            "flags": list(options.flags),
            "casadi": ca.__version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        _publish(tmp, entry, manifest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _cached(
    fn: ca.Function,
    cache: str | Path | None,
    options: CompilerOptions | None,
    extra_c: str = "",
    loader: Loader = _external,
) -> CompiledFunction:
    options = options or CompilerOptions()
    t0 = time.perf_counter()
    root = Path(cache) if cache is not None else default_cache_dir()
    if root.exists() and not root.is_dir():
        raise SymtdcInputError(f"cache: {root} exists and is not a directory")
    key = cache_key(fn, options, extra_c)
    entry = root / key[:2] / key
    memo = _LOADED.get((str(entry), key))
    if memo is not None and _intact(entry, key, memo[1]):  # loaded before in this process
        return CompiledFunction(memo[0], key, entry, True, time.perf_counter() - t0)
    loaded = _load(entry, fn.name(), key, loader)
    hit = loaded is not None
    if loaded is None:
        _build(fn, entry, key, options, extra_c)
        loaded = _load(entry, fn.name(), key, loader)
        if loaded is None:
            raise CompilerError(f"compiled library in {entry} could not be loaded")
    manifest = _manifest(entry)
    if manifest is None:
        raise CompilerError(f"compiled library in {entry} lost its manifest while loading")
    _LOADED[(str(entry), key)] = (loaded, manifest["library"])
    return CompiledFunction(loaded, key, entry, hit, time.perf_counter() - t0)


def compile_function(
    fn: ca.Function,
    cache: str | Path | None = None,
    options: CompilerOptions | None = None,
) -> CompiledFunction:
    """Load ``fn`` as native code from the cache, compiling it first if needed.

    Raises
    ------
    CompilerError
        If the compiler is missing or fails.
    """
    return _cached(fn, cache, options)


__all__ = [
    "CODEGEN_OPTIONS",
    "CompiledFunction",
    "CompilerError",
    "CompilerOptions",
    "cache_key",
    "compile_function",
    "default_cache_dir",
]
