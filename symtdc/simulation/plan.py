"""Run plans: where a compiled run starts, saved so that a new process runs it again
without building anything in CasADi.

A compiled run (``compiled=True``) builds the closed loop symbolically, serializes it to
find its library in the cache (:mod:`symtdc.simulation.compiled`), and computes its
initial state from the model. All of that depends only on the experiment, so after the
first run of an experiment its plan is saved in the cache folder: the library's cache key,
the initial state s_0, the packed gains and parameters, the layouts that unpack the trace,
and the result's settings record (a few kB). A process that runs the same experiment
again loads the library named by the plan and runs the C loop at once; the per-sample
inputs are sampled again with numpy (:func:`~symtdc.simulation.loop.sample_inputs`).

The plan's key is a SHA-256 of the experiment's description (:meth:`Experiment.plan_material
<symtdc.experiment.Experiment.plan_material>`: every field, the resolved gains and
parameters by value) and of what the code it stands for was made by: the size and
modification time of every file of the installed symtdc package, the CasADi and numpy
versions, and the C compiler's path, size and modification time. An edited source file,
another CasADi or another compiler gives another key, so a plan is never used for code it
was not made by; the worst a stale plan can do is not be found.

A plan is used only when its own content is unchanged (it holds a SHA-256 of the rest
of its JSON, checked on load: one edited digit of a gain means no plan) and its library
is still in the cache, unchanged (its SHA-256 is checked as for any cached library) and
built for the plan's sizes; anything else (a missing, corrupt, edited or foreign file)
means no plan, and the run builds as usual and saves a new one. Plans live in
``<cache>/plans/``; deleting them is always safe.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from symtdc._atomic import write_atomic
from symtdc.errors import ToolchainNotFoundError
from symtdc.layout import Field, Layout
from symtdc.simulation.loop import SimSettings
from symtdc.toolchain import find_tool

#: format tag of the plan files
FORMAT = "symtdc-plan/2"

_PACKAGE = Path(__file__).resolve().parents[1]


@functools.cache
def code_identity() -> str:
    """SHA-256 of the relative path, size and modification time of every ``.py`` and
    ``.c`` file of the installed ``symtdc`` folder (what a run's code is made of; the
    ``symtdc.lmi`` and ``symtdc.codegen`` subpackages play no part in a run)."""
    h = hashlib.sha256()
    root = str(_PACKAGE)
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
        rel = os.path.relpath(dirpath, root).replace(os.sep, "/")
        for name in sorted(filenames):
            if name.endswith((".py", ".c")):
                st = os.stat(os.path.join(dirpath, name))
                h.update(f"{rel}/{name}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _compiler_identity(compiler: str) -> str:
    try:
        exe = Path(find_tool(compiler)).resolve()
    except ToolchainNotFoundError:
        return f"{compiler}: not found"
    st = exe.stat()
    return f"{exe}:{st.st_size}:{st.st_mtime_ns}"


def plan_key(material: Mapping[str, Any]) -> str:
    """The key of the plan of an experiment described by ``material`` (module docstring)."""
    import casadi as ca

    from symtdc.simulation.compiled import CompilerOptions

    options = CompilerOptions()
    doc = {
        "format": FORMAT,
        "code": code_identity(),
        "casadi": ca.__version__,
        "numpy": np.__version__,
        "compiler": [options.compiler, list(options.flags), _compiler_identity(options.compiler)],
        "experiment": material,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def content_sha256(doc: Mapping[str, Any]) -> str:
    """SHA-256 of a plan's JSON without its ``sha256`` entry (keys sorted): what the
    entry holds, so that a plan edited after it was saved is not used."""
    body = {k: v for k, v in doc.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _path(root: Path, key: str) -> Path:
    return root / "plans" / key[:2] / f"{key}.json"


def _layout(fields: Any) -> Layout:
    return Layout(tuple(Field(str(f[0]), int(f[1]), int(f[2])) for f in fields))


def _fields(layout: Layout) -> list[list[Any]]:
    return [[f.name, f.rows, f.cols] for f in layout.fields]


def save_plan(root: str | Path | None, key: str, run: Any) -> Path | None:
    """Save the plan of ``run`` (a :class:`~symtdc.simulation.run.NativeRun`) under
    ``key``; returns its path, or None when it was not saved: its settings record does
    not survive JSON unchanged, or the cache folder is not writable (a plan only saves
    time, so neither is an error)."""
    from symtdc.simulation.compiled import default_cache_dir

    base = Path(root) if root is not None else default_cache_dir()
    shape = run.shape
    doc = {
        "format": FORMAT,
        "key": key,
        "library_key": run.library_key,
        "sizes": [getattr(run.native, k) for k in ("ns", "nu", "ny", "nacc", "np_", "nth")],
        "s0": run.s0.tolist(),
        "p": run.p.tolist(),
        "theta": run.theta.tolist(),
        "n": shape.n,
        "controller": shape.controller,
        "model": shape.model,
        "trace": _fields(shape.trace),
        "state": _fields(shape.state),
        "z": _fields(shape.z),
        "meta": run.meta,
    }
    try:
        doc["sha256"] = content_sha256(doc)
        text = json.dumps(doc)
    except (TypeError, ValueError):
        return None
    if json.loads(text)["meta"] != run.meta:  # e.g. a tuple, which JSON makes a list
        return None
    path = _path(base, key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text + "\n")
    except OSError:
        return None
    return path


def load_plan(root: str | Path | None, key: str, settings: SimSettings) -> Any:
    """The :class:`~symtdc.simulation.run.NativeRun` of the plan saved under ``key``, with
    its library loaded, or None when there is no usable plan (module docstring)."""
    from symtdc.simulation.compiled import _load, default_cache_dir
    from symtdc.simulation.native import load_native_loop
    from symtdc.simulation.run import NativeRun, RunShape

    base = Path(root) if root is not None else default_cache_dir()
    try:
        doc = json.loads(_path(base, key).read_text())
        if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("key") != key:
            return None
        if doc.get("sha256") != content_sha256(doc):  # edited since it was saved
            return None
        lib_key = str(doc["library_key"])
        sizes = [int(x) for x in doc["sizes"]]
        if len(sizes) != 6:
            return None
        entry = base / lib_key[:2] / lib_key
        native = _load(entry, "", lib_key, lambda _n, lib: load_native_loop(lib, *sizes))
        if native is None:
            return None
        shape = RunShape(
            int(doc["n"]), str(doc["controller"]), str(doc["model"]), _layout(doc["trace"]),
            _layout(doc["state"]), _layout(doc["z"]), settings,
        )  # fmt: skip
        arrays = [np.array(doc[k], dtype=float) for k in ("s0", "p", "theta")]
        for a in arrays:
            a.flags.writeable = False
        ns, _, ny, _, np_, nth = sizes
        if [a.size for a in arrays] != [ns, np_, nth] or shape.trace.size != ny:
            return None
        if not isinstance(doc["meta"], dict):
            return None
    except (OSError, ValueError, KeyError, TypeError, IndexError, ctypes.ArgumentError):
        return None
    return NativeRun(native, *arrays, shape, doc["meta"], lib_key)


__all__ = ["FORMAT", "code_identity", "content_sha256", "load_plan", "plan_key", "save_plan"]
