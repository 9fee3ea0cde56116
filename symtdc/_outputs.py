"""Checks on output paths, made before a run so a finished run is never lost to them; and
the one JSON-plain helper (:func:`plain`, :func:`record`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from symtdc.errors import ParameterError


def plot_formats() -> tuple[str, ...]:
    """File suffixes matplotlib can write."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(FigureCanvasBase.get_supported_filetypes()))


def check_output_path(label: str, path: Path | str, formats: tuple[str, ...] | None = None) -> Path:
    """Make sure ``path`` can be written: not a directory, parent creatable and writable.

    Raises
    ------
    ParameterError
        Naming the option (``label``), the path and what is wrong with it.
    """
    path = Path(path)
    if path.is_dir():
        raise ParameterError(f"{label}: {str(path)!r} is a directory; expected a file path")
    if formats is not None and path.suffix.lstrip(".").lower() not in formats:
        raise ParameterError(
            f"{label}: cannot write {path.suffix or 'no suffix'!r} files; "
            f"expected one of {', '.join('.' + f for f in formats)}"
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(
            f"{label}: cannot create folder {str(path.parent)!r} ({exc.strerror})"
        ) from None
    existed = path.exists()
    try:  # a real probe: permissions alone do not tell (e.g. /proc, read-only mounts)
        with path.open("a"):
            pass
    except OSError as exc:
        raise ParameterError(f"{label}: cannot write {str(path)!r} ({exc.strerror})") from None
    if not existed:
        path.unlink()
    return path


def check_output_dir(label: str, path: Path | str) -> Path:
    """Make sure ``path`` is a folder this process can write into, creating it if needed.

    Raises
    ------
    ParameterError
        Naming the option, the path and what is wrong (a file, a path under a file, a
        read-only folder).
    """
    if isinstance(path, str) and not path.strip():
        raise ParameterError(f"{label}: expected a folder, got an empty path")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{label}: {str(path)!r} is a file; expected a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(
            f"{label}: cannot create folder {str(path)!r} ({exc.strerror})"
        ) from None
    try:  # a real probe: permissions alone do not tell (e.g. root, read-only mounts)
        import tempfile

        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
    except OSError as exc:
        raise ParameterError(f"{label}: cannot write into {str(path)!r} ({exc.strerror})") from None
    return path


def check_distinct(paths: dict[str, Path | str | None]) -> None:
    """Refuse two options that name one file (the second write would replace the first).

    Raises
    ------
    ParameterError
        Naming both options and the file.
    """
    seen: dict[Path, str] = {}
    for label, path in paths.items():
        if path is None:
            continue
        key = Path(path).resolve()
        if key in seen:
            raise ParameterError(
                f"{seen[key]} and {label} both name {str(path)!r}; give each output its own file"
            )
        seen[key] = label


def plain(v: Any, finite: bool = False) -> Any:
    """A JSON-like copy of ``v``: mappings with text keys, tuples, lists and sets to
    lists, numpy arrays and scalars to Python lists and numbers; with ``finite``, NaN and
    infinities to None (valid JSON). The one JSON-plain helper of the package."""
    if isinstance(v, Mapping):
        return {str(k): plain(x, finite) for k, x in v.items()}
    if isinstance(v, (tuple, list, set, frozenset)):
        return [plain(x, finite) for x in v]
    if hasattr(v, "tolist") and getattr(v, "ndim", 0) > 0:  # numpy arrays
        return plain(v.tolist(), finite)
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        v = v.item()
    if finite and isinstance(v, float) and not math.isfinite(v):
        return None
    return v


#: metadata key of the name a dataclass field has in its :func:`record`
JSON_NAME = "symtdc.json"


def json_name(name: str, **field_options: Any) -> Any:
    """A dataclass field that :func:`record` writes under ``name``."""
    return dataclasses.field(metadata={JSON_NAME: name}, **field_options)


def record(obj: Any) -> dict[str, Any]:
    """The plain-JSON view of dataclass ``obj``: every field in declaration order, under
    its name (or the one :func:`json_name` gives it), through :func:`plain`. A dataclass
    whose view is just its fields takes it as its ``as_dict`` (``as_dict = record``)."""
    return {
        f.metadata.get(JSON_NAME, f.name): plain(getattr(obj, f.name))
        for f in dataclasses.fields(obj)
    }
