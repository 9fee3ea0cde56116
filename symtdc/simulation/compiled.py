"""Native code for CasADi Functions, cached on disk.

A Function is generated as C by CasADi's code generator, compiled by gcc into a shared
library and loaded with ``casadi.external``. The library is cached, keyed by a SHA-256
of the serialized Function, the compiler, its version and flags, and the CasADi version:
anything that changes the code changes the key, and nothing else does. Gains,
parameters, initial states and references are inputs of the closed-loop step, so runs
that differ only in them share one library.

Each entry is a directory holding the C source, the library, whatever else its builder
keeps beside them (a compiled loop's run records, :mod:`symtdc.simulation.run`) and a
``manifest.json`` with the key and the SHA-256 of every one of those files. An entry whose
manifest is missing or unreadable, one of whose files does not match its hash, or that
fails to load is rebuilt, never used; a file the manifest does not list is never read.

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
from symtdc.memo import Memo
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

#: libraries loaded in this process, by (entry, key): the loaded object and its file name
_LOADED: Memo[tuple[Any, str]] = Memo("loaded libraries", 64)


def _manifest(entry: Path) -> dict[str, Any] | None:
    """The entry's manifest if it is readable and of the right shape, else None.

    Right shape: an object whose ``key``, ``library`` and ``library_sha256`` are strings,
    ``library`` a plain file name inside the entry, and whose ``files`` (what the build
    made) and ``extra`` (added since, :func:`add_extra`) map plain file names to their
    SHA-256, the library's among the files. Anything else (valid JSON of another shape
    included) marks the entry corrupt, to be rebuilt.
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
    files = manifest.setdefault("files", {manifest["library"]: manifest["library_sha256"]})
    if not isinstance(files, dict) or files.get(manifest["library"]) != manifest["library_sha256"]:
        return None
    extra = manifest.setdefault("extra", {})
    if not isinstance(extra, dict):
        return None
    for name, digest in (*files.items(), *extra.items()):
        if not (isinstance(digest, str) and _plain_name(name)):
            return None
    return manifest


def _plain_name(name: object) -> bool:
    """A plain file name inside an entry (no folder, not ``.`` or ``..``)."""
    return isinstance(name, str) and Path(name).name == name and name not in ("", ".", "..")


def _verified(entry: Path, manifest: dict[str, Any]) -> bool:
    """Every file the build made is in the entry with its SHA-256 (the files added later,
    :func:`add_extra`, are checked one by one when read)."""
    try:
        return all(_sha256(entry / n) == d for n, d in manifest["files"].items())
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
    """Write ``manifest``, with the SHA-256 of every file of the built folder ``tmp``, into
    it and make it the cache ``entry`` (atomic: a concurrent reader sees the old or the
    new entry)."""
    import shutil

    files = sorted(p.name for p in tmp.iterdir() if p.is_file() and p.name != "manifest.json")
    manifest = {**manifest, "files": {name: _sha256(tmp / name) for name in files}}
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
    if manifest is None or manifest["key"] != key or not _verified(entry, manifest):
        return None
    try:
        return loader(name, entry / manifest["library"])
    except (OSError, ValueError, RuntimeError):
        return None


def open_entry(
    entry: Path, key: str, name: str, loader: Loader, build: Callable[[], None]
) -> tuple[Any, bool]:
    """The library of cache ``entry`` (key ``key``) loaded by ``loader``, and whether it
    was in the cache: loaded once per process while its files stay as they were, else
    loaded from disk, else ``build()`` makes the entry first.

    Raises
    ------
    CompilerError
        If the entry ``build`` made cannot be loaded.
    """
    memo, manifest = _LOADED.peek((str(entry), key)), _manifest(entry)
    if (  # loaded before in this process, and its entry still holds what was loaded
        memo is not None
        and manifest is not None
        and (manifest["key"], manifest["library"]) == (key, memo[1])
        and _verified(entry, manifest)
    ):
        return memo[0], True
    loaded = _load(entry, name, key, loader)
    hit = loaded is not None
    if loaded is None:
        build()
        loaded = _load(entry, name, key, loader)
        if loaded is None:
            raise CompilerError(f"compiled library in {entry} could not be loaded")
    manifest = _manifest(entry)
    if manifest is None:
        raise CompilerError(f"compiled library in {entry} lost its manifest while loading")
    _LOADED.drop((str(entry), key))
    _LOADED.get((str(entry), key), lambda: (loaded, manifest["library"]))
    return loaded, hit


def read_extra(entry: Path, key: str, name: str) -> str | None:
    """The text of file ``name`` that :func:`add_extra` put into cache ``entry``, or None
    when the entry or the file is missing, edited or not in its manifest."""
    manifest = _manifest(entry)
    if manifest is None or manifest["key"] != key or name not in manifest["extra"]:
        return None
    try:
        data = (entry / name).read_bytes()
    except OSError:
        return None
    if hashlib.sha256(data).hexdigest() != manifest["extra"][name]:
        return None
    return data.decode("utf-8", errors="replace")


def add_extra(entry: Path, key: str, name: str, text: str) -> bool:
    """Add file ``name`` holding ``text`` to cache ``entry`` and to its manifest (each
    written whole, then renamed into place); False when the entry is not that of ``key``
    or not writable. Two processes adding at once may lose one file's listing: an unlisted
    file is never read, so the worst is building it again."""
    from symtdc._outputs import write_atomic

    manifest = _manifest(entry)
    if manifest is None or manifest["key"] != key or not _plain_name(name):
        return False
    try:
        write_atomic(entry / name, text)
        extra = {**manifest["extra"], name: _sha256(entry / name)}
        text = json.dumps({**manifest, "extra": extra}, indent=2) + "\n"
        write_atomic(entry / "manifest.json", text)
    except OSError:
        return False
    return True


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
    loaded, hit = open_entry(
        entry, key, fn.name(), loader, lambda: _build(fn, entry, key, options, extra_c)
    )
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
    "add_extra",
    "cache_key",
    "compile_function",
    "default_cache_dir",
    "open_entry",
    "read_extra",
]
