"""How the tool's output files are written: their paths checked before a run, so a finished
run is never lost to them; each file whole or not at all; JSON from plain values.

- :func:`check_output_path`, :func:`check_output_dir`, :func:`check_distinct`: the checks.
- :func:`atomic_open`, :func:`write_atomic`: a reader (or a run killed half way) sees the
  old file or the new one, never a mix: the data goes to a temporary file in the target's
  folder, is flushed to disk, and replaces the target with :func:`os.replace`, which is
  atomic within one file system.
- :func:`plain`, :func:`record`: the one JSON-plain helper.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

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


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kw: object) -> Iterator[IO]:  # type: ignore[type-arg]
    """Open a temporary file that replaces ``path`` when the block ends without error.

    On an error (a full disk, an interrupt) the temporary file is removed and ``path``
    is left as it was. ``mode`` is ``"w"`` or ``"wb"``; ``kw`` goes to :func:`open`.
    A ``path`` that exists and is not a regular file (``/dev/stdout``, a pipe,
    ``/dev/full``) is written in place: it cannot be replaced, only written to.
    """
    import tempfile  # imported when a file is written, not by every command at start-up

    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            with open(path, mode, **kw) as fh:  # type: ignore[call-overload]
                yield fh
            return
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give what open() would
            with open(fd, mode, **kw) as fh:  # type: ignore[call-overload]
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        with contextlib.suppress(OSError):  # the rename to disk, where the platform allows it
            folder = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(folder)
            finally:
                os.close(folder)
    except OSError as exc:
        if exc.filename is None:  # a failed write names no file: name the target
            exc.filename = str(path)
        raise


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_open`); returns ``path``."""
    binary = isinstance(data, bytes)
    with atomic_open(path, "wb" if binary else "w", **({} if binary else {"newline": ""})) as fh:
        fh.write(data)
    return Path(path)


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
