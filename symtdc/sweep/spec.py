"""Sweep specifications: a grid, a CSV of cases, or a Monte Carlo spec, into cases.

A case is a dict of changes to one base experiment. Names:

* arm parameters ``m, l, lc, I, g, Fc, Fv``;
* the controller's gains by symbol (``KP``, ``beta``, ``T``, ``k1`` ...);
* ``q0``, ``dq0`` (initial state), ``payload`` (kg, a point mass at the tip of the last
  link), ``reference`` (text, see :meth:`symtdc.reference.Reference.parse`), ``seed``,
  ``noise_std`` and ``encoder_counts`` (the sensor);
* with ``--plant mujoco``, the unmodeled dynamics ``unmodeled_damping``,
  ``unmodeled_armature``, ``unmodeled_frictionloss`` (per joint) and
  ``unmodeled_payload`` (kg), which replace the ``--unmodeled`` value of that name
  (docs/mujoco.md);
* a per-joint entry by its 1-based flat name: ``m_2``, ``KP_1``, ``q0_2``.

A scalar value for a per-joint name applies to every joint. None of these change the
structure of the closed-loop step, so a whole sweep runs on one compiled step.

Monte Carlo spec (JSON)::

    {"runs": 1000, "seed": 7,
     "parameters": {
        "m":       {"scale": "uniform", "low": 0.7, "high": 1.3},
        "Fc":      {"scale": "uniform", "low": 0.0, "high": 3.0},
        "payload": {"dist": "uniform", "low": 0.0, "high": 0.2},
        "q0_1":    {"dist": "normal", "mean": 0.0, "std": 0.01}}}

``dist`` draws the value itself, ``scale`` a factor on the nominal value; per-joint names
draw each joint independently. Distributions: ``uniform`` (low <= high), ``normal``
(std >= 0). The spec is checked against a JSON Schema first (:mod:`symtdc.sweep.mc_schema`):
unknown keys, non-integer runs or seeds, more than ``MAX_RUNS`` runs, and ``dist`` with
``scale`` are errors. Two names that set one entry (``m`` and ``m_1``) are refused in
every kind of spec.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.errors import ParameterError, UnknownNameError
from symtdc.options import ARM_NAMES, ARM_SCALARS, split_joint
from symtdc.simulation.plant import UNMODELED
from symtdc.sweep.mc_schema import check_override, load_spec_text, validate_spec

#: the MuJoCo plant's unmodeled dynamics (``--unmodeled``) as sweep names
UNMODELED_NAMES: tuple[str, ...] = tuple(f"unmodeled_{k}" for k in UNMODELED)
#: names that are not gains or arm parameters
EXTRA_NAMES: tuple[str, ...] = (
    "q0", "dq0", "payload", "reference", "seed", "noise_std", "encoder_counts",
    *UNMODELED_NAMES,
)  # fmt: skip
SCALAR_NAMES: frozenset[str] = ARM_SCALARS | {
    "payload", "seed", "noise_std", "encoder_counts", "unmodeled_payload",
}  # fmt: skip


@dataclass(frozen=True)
class Case:
    """One case: an id and its changes to the base experiment."""

    id: int
    changes: Mapping[str, Any]


def param_sizes(params: Any, n: int) -> dict[str, int | None]:
    """Entries of each model parameter (None: one value); the planar arm's by default."""
    if params is not None:
        return params.sizes()
    return {k: None if k in ARM_SCALARS else n for k in ARM_NAMES}


def check_name(
    name: str, gain_names: Sequence[str], n: int, params: Any = None
) -> tuple[str, int | None]:
    """Split ``KP_2`` into (``KP``, 1); check the name exists. Raises UnknownNameError.

    ``params`` (an ArmParams or a URDF model's UrdfParams) names the model parameters;
    by default those of the planar arm.
    """
    sizes = param_sizes(params, n)
    base, index = split_joint(name)
    known = set(gain_names) | set(sizes) | set(EXTRA_NAMES)
    if base not in known and index is not None and name in known:
        base, index = name, None
    if base not in known:
        raise UnknownNameError(
            f"sweep: unknown parameter {name!r}; expected a gain {sorted(gain_names)}, an arm "
            f"parameter {list(sizes)}, one of {list(EXTRA_NAMES)}, or NAME_i for joint i"
        )
    if index is not None:
        scalar = base in SCALAR_NAMES or (base in sizes and sizes[base] is None)
        size = sizes.get(base) or n
        if scalar or base == "reference":
            raise ParameterError(f"sweep: {base!r} has no per-joint entries, got {name!r}")
        if not 0 <= index < size:
            raise ParameterError(f"sweep: {name!r} names joint {index + 1}, the arm has {n}")
    return base, index


def check_names(
    names: Sequence[str], gain_names: Sequence[str], n: int, label: str, params: Any = None
) -> None:
    """Check every name, and that no two of them set the same entry.

    ``KP`` and ``KP_1`` together (or ``KP`` twice) would make a case's value depend on
    the order the names are applied in, so they are refused.

    Raises
    ------
    ParameterError
        Naming both names of the first conflict.
    """
    seen: dict[tuple[str, int | None], str] = {}
    for name in names:
        base, index = check_name(name, gain_names, n, params)
        # the same entry, or the whole name and one of its joints (in either order)
        clash = next(
            (v for (b, i), v in seen.items() if b == base and (i == index or None in (i, index))),
            None,
        )
        if clash is not None:
            what = "is given twice" if clash == name else f"and {clash!r} both set {base!r}"
            raise ParameterError(
                f"{label}: {name!r} {what}; the result would depend on their order, so give "
                "each entry once (NAME for every joint, or NAME_i per joint)"
            )
        seen[(base, index)] = name


def _number(name: str, text: object) -> float:
    try:
        x = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"sweep: {name}: expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"sweep: {name}: expected a finite number, got {text!r}")
    return x


def grid_cases(
    grid: Mapping[str, Sequence[Any]], gain_names: Sequence[str], n: int, params: Any = None
) -> list[Case]:
    """Every combination of the grid's values (first name varies slowest)."""
    if not grid:
        raise ParameterError("sweep: the grid is empty; give at least one NAME=V1,V2,...")
    check_names(list(grid), gain_names, n, "--grid", params)
    for name, values in grid.items():
        if len(values) == 0:
            raise ParameterError(f"sweep: grid {name!r} has no values")
    names = list(grid)
    combos = itertools.product(*(grid[k] for k in names))
    return [Case(i, dict(zip(names, combo, strict=True))) for i, combo in enumerate(combos)]


def parse_grid(texts: Sequence[str]) -> dict[str, list[float]]:
    """``NAME=V1,V2,...`` arguments into a grid."""
    grid: dict[str, list[float]] = {}
    for text in texts:
        name, sep, rhs = text.partition("=")
        name = name.strip()
        if not sep or not name or not rhs.strip():
            raise ParameterError(
                f"--grid: expected NAME=V1,V2,... such as beta=10,20, got {text!r}"
            )
        if name in grid:
            raise ParameterError(f"--grid {name}: given twice")
        grid[name] = [_number(f"--grid {name}", x) for x in rhs.split(",")]
    return grid


def csv_cases(
    path: str | Path, gain_names: Sequence[str], n: int, params: Any = None
) -> list[Case]:
    """One case per row; columns are names (``case`` optional, the case id)."""
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            header = next(csv.reader(fh), [])
            fh.seek(0)
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ParameterError(f"--cases: cannot read {path} ({exc.strerror})") from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ParameterError(f"--cases: {path} is not a readable CSV ({exc})") from None
    if not rows:
        raise ParameterError(f"--cases: {path} has no cases (a header and at least one row)")
    cols = [c for c in header if c != "case"]
    if not cols:
        raise ParameterError(f"--cases: {path} has no parameter columns")
    if any(None in row for row in rows):
        raise ParameterError(f"--cases: {path} has a row with more fields than the header")
    check_names([c.strip() for c in cols], gain_names, n, f"--cases {path.name}", params)
    if header.count("case") > 1:
        raise ParameterError(f"--cases {path.name}: 'case' is given twice")
    cases = []
    for i, row in enumerate(rows):
        cid = int(_number("case", row["case"])) if row.get("case") not in (None, "") else i
        changes: dict[str, Any] = {}
        for c in cols:
            value = row[c]
            if value in (None, ""):
                continue
            changes[c] = (
                value if c == "reference" else _number(f"{path.name} row {i + 1} {c}", value)
            )
        cases.append(Case(cid, changes))
    ids = [c.id for c in cases]
    if len(set(ids)) != len(ids):
        raise ParameterError(f"--cases: {path} repeats case ids")
    return cases


def _draw(rng: np.random.Generator, name: str, d: Mapping[str, Any], size: int) -> np.ndarray:
    """``size`` draws of one distribution, whose keys the schema has checked."""
    if d.get("dist", d.get("scale")) == "normal":
        mean, std = _number(f"{name}.mean", d.get("mean", 0.0)), _number(f"{name}.std", d["std"])
        return rng.normal(mean, std, size)
    low, high = _number(f"{name}.low", d["low"]), _number(f"{name}.high", d["high"])
    if high < low:
        raise ParameterError(f"monte carlo {name}: high {high} < low {low}")
    return rng.uniform(low, high, size)


def monte_carlo_cases(
    spec: Mapping[str, Any],
    nominal: Mapping[str, Any],
    gain_names: Sequence[str],
    n: int,
    runs: int | None = None,
    seed: int | None = None,
    params_obj: Any = None,
) -> list[Case]:
    """Cases drawn from a Monte Carlo spec (module docstring); deterministic in the seed.

    ``nominal`` maps every name to its base value (tuple per joint or float), for
    ``scale`` entries; ``params_obj`` names the model parameters (default: the planar
    arm's, :func:`check_name`).
    """
    merged = dict(spec) if isinstance(spec, Mapping) else spec
    if isinstance(merged, dict):
        for key, override, flag in (("runs", runs, "--runs"), ("seed", seed, "--mc-seed")):
            if override is not None:
                check_override(key, override, flag)
                merged[key] = override
    validate_spec(merged)
    if "runs" not in merged:
        raise ParameterError('monte carlo: give "runs" in the spec or --runs')
    runs, seed = int(merged["runs"]), int(merged.get("seed", 0))
    params = merged["parameters"]
    check_names(list(params), gain_names, n, "monte carlo", params_obj)
    rng = np.random.default_rng(seed)
    columns: dict[str, np.ndarray] = {}
    for name, d in params.items():
        base, index = check_name(name, gain_names, n, params_obj)
        if base == "reference":
            raise ParameterError("monte carlo: 'reference' cannot be drawn; use --cases")
        sizes = param_sizes(params_obj, n)
        if index is not None or base in SCALAR_NAMES or (base in sizes and sizes[base] is None):
            count = 1
        else:
            count = sizes.get(base) or n
        draws = _draw(rng, name, d, runs * count).reshape(runs, -1)
        if "scale" in d:
            if base not in nominal or nominal[base] is None:
                raise ParameterError(f"monte carlo {name}: has no nominal value to scale")
            nom = np.atleast_1d(np.asarray(nominal[base], dtype=float))
            draws = draws * (nom[index] if index is not None else nom)
        columns[name] = draws
    cases = []
    for i in range(runs):
        changes = {
            k: (tuple(v[i]) if v.shape[1] > 1 else float(v[i, 0])) for k, v in columns.items()
        }
        cases.append(Case(i, changes))
    return cases


def load_monte_carlo(path: str | Path) -> dict[str, Any]:
    """Read a Monte Carlo spec (JSON), checked against :data:`mc_schema.SCHEMA`."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) else "not text"
        raise ParameterError(f"--monte-carlo: cannot read {path} ({why})") from None
    data = load_spec_text(text, str(path))
    if not isinstance(data, dict):
        raise ParameterError(f"--monte-carlo: {path} must hold a JSON object")
    validate_spec(data, f"--monte-carlo {path}")
    return data
