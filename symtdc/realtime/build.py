"""The C of a realtime controller: codegen's kernel and C API, plus a binding, cached.

The sources are exactly those of ``symtdc codegen`` (its kernel, ``<prefix>.h`` and
``<prefix>.c``, made by :mod:`symtdc.codegen`'s own functions) and are compiled with its
flags (:func:`symtdc.codegen.flags.c_flags`, ``-ffp-contract=off``), so the arithmetic
is the object code of ``codegen --target host``. A binding is linked beside them:

* ``"extension"``: ``binding.c``, a CPython extension (``METH_FASTCALL``, numpy arrays
  read in place), compiled against this Python's and numpy's headers;
* ``"ctypes"``: no binding; the library is called through ctypes with pointers to
  preallocated numpy buffers (used when Python's headers are not installed).

The library is cached like every compiled library of symtdc
(:mod:`symtdc.simulation.compiled`: same folder, entry layout and manifest, the library's
SHA-256 checked before it is loaded), keyed by a SHA-256 of every source text, the
compile commands, the compiler's version and, for the extension, the Python ABI and
numpy's version.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.codegen import capi, flags
from symtdc.codegen.errors import BuildError
from symtdc.codegen.export import c_sources
from symtdc.codegen.options import ExportOptions
from symtdc.codegen.toolchain import host_gcc, run
from symtdc.controllers.base import Controller
from symtdc.errors import SymtdcInputError
from symtdc.simulation import compiled
from symtdc.toolchain import render

BACKENDS: tuple[str, ...] = ("auto", "extension", "ctypes")
#: flags of the binding (the controller's own C takes codegen's flags)
BINDING_FLAGS: tuple[str, ...] = ("-std=c11", "-O2", "-Wall", "-Wextra", "-Werror")
BINDING_SOURCE = Path(__file__).with_name("binding.c")


@dataclass(frozen=True)
class Sources:
    """The C of one controller as codegen writes it.

    Attributes
    ----------
    spec
        What the C API was generated from (prefix, layouts, z0, default gains).
    options
        The export options.
    texts
        File name -> text: ``<prefix>.h``, ``<prefix>.c`` and the kernel's two files.
    """

    spec: capi.ApiSpec
    options: ExportOptions
    texts: dict[str, str]


def generate(controller: Controller, options: ExportOptions) -> Sources:
    """The sources ``symtdc codegen`` writes for ``controller`` with ``options``.

    Raises
    ------
    symtdc.codegen.CodegenError
        If the controller breaks the contract or cannot be made into C.
    """
    spec, _kernel, texts = c_sources(controller, options)
    return Sources(spec, options, texts)


def python_headers() -> Path | None:
    """Folder of ``Python.h`` for this interpreter, or None when it is not installed."""
    inc = Path(sysconfig.get_paths()["include"])
    return inc if (inc / "Python.h").is_file() else None


def choose_backend(backend: str) -> str:
    """``backend`` with ``"auto"`` made concrete (the extension when it can be built).

    Raises
    ------
    SymtdcInputError
        For an unknown name, or ``"extension"`` without Python's headers.
    """
    if backend not in BACKENDS:
        raise SymtdcInputError(f"backend: unknown {backend!r}; expected one of {list(BACKENDS)}")
    if backend == "ctypes":
        return backend
    if python_headers() is None:
        if backend == "extension":
            raise SymtdcInputError(
                "backend 'extension': Python.h not found in "
                f"{sysconfig.get_paths()['include']}; install Python's headers (Debian: "
                "apt-get install python3-dev) or use backend='ctypes'"
            )
        return "ctypes"
    return "extension"


@dataclass(frozen=True)
class Plan:
    """Everything one build depends on, and its key."""

    sources: Sources
    backend: str
    module: str
    files: dict[str, str]
    commands: list[list[str]]
    library: str
    key: str


def plan(sources: Sources, backend: str) -> Plan:
    """The files and compile commands of ``sources`` with ``backend``, and their key."""
    gcc = host_gcc()
    ctrl_flags = [*flags.c_flags(sources.options.is_float), "-fPIC"]
    files = dict(sources.texts)
    c_files = [f"{sources.spec.prefix}.c", f"{sources.spec.kernel}.c"]  # API, kernel
    commands = [[gcc, *ctrl_flags, "-c", c, "-o", c[:-2] + ".o"] for c in c_files]
    objects = [c[:-2] + ".o" for c in c_files]
    identity = ["gcc " + compiled._compiler_version(gcc)]
    key_head = hashlib.sha256()
    for name in sorted(files):
        key_head.update(f"{name}\0{files[name]}\0".encode())
    module = ""
    if backend == "extension":
        module = f"_symtdc_rt_{key_head.hexdigest()[:16]}"
        # the controller's C API under the names binding.c uses
        P, U = sources.spec.prefix, sources.spec.upper
        files["rt_config.h"] = render("symtdc.realtime", "rt_config.h.j2", P=P, U=U, module=module)
        files["binding.c"] = BINDING_SOURCE.read_text()
        inc = [f"-I{python_headers()}", f"-I{np.get_include()}"]
        commands.append([gcc, *BINDING_FLAGS, "-fPIC", *inc, "-c", "binding.c", "-o", "binding.o"])
        objects.append("binding.o")
        identity += [
            sys.implementation.cache_tag,
            str(sysconfig.get_config_var("EXT_SUFFIX")),
            np.__version__,
        ]
    library = "LIBRARY"  # placeholder, a fresh name per build (compiled._build says why)
    commands.append([gcc, "-shared", *objects, "-o", library, "-lm"])
    h = hashlib.sha256()
    for part in [
        backend,
        *identity,
        *(f"{n}\0{files[n]}" for n in sorted(files)),
        *(" ".join(c[1:]) for c in commands),
    ]:
        h.update(part.encode())
        h.update(b"\0")
    return Plan(sources, backend, module, files, commands, library, h.hexdigest())


def _build(p: Plan, entry: Path) -> None:
    import shutil
    import tempfile
    import uuid

    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{p.key[:12]}-", dir=entry.parent))
    except OSError as exc:
        raise SymtdcInputError(
            f"cache: cannot write into {str(entry.parent.parent)!r} ({exc.strerror}); "
            "choose a writable cache folder"
        ) from None
    try:
        for name, text in p.files.items():
            (tmp / name).write_text(text)
        stem = p.module or f"rt_{p.sources.spec.prefix}"
        lib = compiled._library_name(f"{stem}-{uuid.uuid4().hex[:12]}")
        for cmd in p.commands:
            args = [lib if a == p.library else a for a in cmd]
            out = args.index("-o") + 1
            args[out] = str(tmp / args[out])  # absolute: a failure's log goes beside it
            try:
                run(args, "realtime build (gcc)", cwd=tmp)
            except BuildError as exc:  # keep the log: the build folder is removed below
                log = Path(f"{args[out]}.log")
                kept = entry.parent / f"{p.key[:12]}-build.log"
                if log.is_file():
                    shutil.copyfile(log, kept)
                raise BuildError(str(exc).replace(str(log), str(kept))) from None
        for obj in tmp.glob("*.o"):
            obj.unlink()
        manifest = {
            "key": p.key,
            "function": p.sources.spec.prefix,
            "library": lib,
            "library_sha256": compiled._sha256(tmp / lib),
            "backend": p.backend,
            "module": p.module,
            "compiler": compiled._compiler_version(p.commands[0][0]),
            "commands": [" ".join(c[1:]) for c in p.commands],
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        compiled._publish(tmp, entry, manifest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _ctypes_load(_name: str, lib: Path) -> Any:
    return ctypes.CDLL(str(lib))


def _extension_loader(module: str) -> compiled.Loader:
    def load(_name: str, lib: Path) -> Any:
        spec = importlib.util.spec_from_file_location(module, lib)
        if spec is None or spec.loader is None:
            raise RuntimeError(f"{lib} is not a Python extension")
        try:
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
        except ImportError as exc:
            raise RuntimeError(str(exc)) from None
        return mod

    return load


@dataclass(frozen=True)
class Loaded:
    """A loaded library and where it came from.

    Attributes
    ----------
    library
        The extension module, or the ``ctypes.CDLL``.
    plan
        What was built.
    path
        The cache entry (folder).
    cache_hit
        True when it was loaded without compiling.
    """

    library: Any
    plan: Plan
    path: Path
    cache_hit: bool


def load(sources: Sources, backend: str, cache: str | Path | None = None) -> Loaded:
    """The compiled library of ``sources`` from the cache, built first if needed.

    Raises
    ------
    symtdc.codegen.BuildError
        If gcc fails.
    """
    p = plan(sources, backend)
    root = Path(cache) if cache is not None else compiled.default_cache_dir()
    if root.exists() and not root.is_dir():
        raise SymtdcInputError(f"cache: {root} exists and is not a directory")
    entry = root / p.key[:2] / p.key
    loader = _extension_loader(p.module) if backend == "extension" else _ctypes_load
    lib, hit = compiled.open_entry(
        entry, p.key, p.sources.spec.prefix, loader, lambda: _build(p, entry)
    )
    return Loaded(lib, p, entry, hit)
