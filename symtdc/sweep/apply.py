"""Turn a case's changes into the numbers one closed-loop run takes as inputs."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from symtdc.controllers.base import Gains
from symtdc.errors import ParameterError, SymtdcInputError
from symtdc.options import apply_overrides, split_joint
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.sweep.spec import EXTRA_NAMES, Case


@dataclass(frozen=True)
class CaseInputs:
    """Everything that differs between the runs of one sweep."""

    #: ArmParams, or the UrdfParams of a URDF model
    params: Any
    gains: Gains
    q0: tuple[float, ...] | None
    dq0: tuple[float, ...] | None
    reference: Reference | None
    seed: int | None
    noise_std: float | None
    encoder_counts: int | None = None
    #: the closed-loop initial state, filled in by :func:`symtdc.sweep.runner.prepare`
    s0: np.ndarray | None = None
    #: the MuJoCo plant's unmodeled dynamics the case sets (``unmodeled_damping`` ...),
    #: by their ``--unmodeled`` names
    unmodeled: Mapping[str, tuple[float, ...]] | None = None


def _vector(current: Any, value: Any, index: int | None, n: int, name: str) -> tuple[float, ...]:
    if index is not None:
        vec = list(current)
        vec[index] = float(value)
        return tuple(vec)
    if isinstance(value, (tuple, list, np.ndarray)):
        if len(value) != n:
            raise ParameterError(
                f"sweep {name}: expected {n} values (one per joint), got {len(value)}"
            )
        return tuple(float(x) for x in value)
    return (float(value),) * n


def add_payload(params: Any, mass: float) -> Any:
    """A point mass at the tip of the last link: mass, centre of mass and inertia combine.

    On a URDF model (UrdfParams) the mass adds to theta's payload on its frame, at the
    payload's centre of mass.
    """
    if mass < 0:
        raise ParameterError(f"sweep payload: must be >= 0 kg, got {mass}")
    if not isinstance(params, ArmParams):
        return params.replace(payload_m=params.payload_m + mass)
    n = params.n
    m, lc, inertia, length = params.m[-1], params.lc[-1], params.I[-1], params.l[-1]
    total = m + mass
    # exact when the link's mass is already at its tip (point-mass arms)
    lc_new = length if lc == length else (m * lc + mass * length) / total
    inertia_new = inertia + m * (lc - lc_new) ** 2 + mass * (length - lc_new) ** 2
    return params.replace(
        m=(*params.m[: n - 1], total),
        lc=(*params.lc[: n - 1], lc_new),
        I=(*params.I[: n - 1], inertia_new),
    )


def apply_case(
    case: Case,
    params: Any,
    gains: Gains,
    n: int,
    q0: tuple[float, ...] | None = None,
    dq0: tuple[float, ...] | None = None,
    reference: Reference | None = None,
) -> CaseInputs:
    """The inputs of ``case`` on top of the base ``params``, ``gains`` and initial state
    (``q0``, ``dq0``: the base experiment's, for entries such as ``q0_2``).

    An entry of q0 the case leaves unset keeps the base ``q0`` if the experiment gives
    one, else q_d(0) of the case's own reference (or of the base ``reference``), as a
    single run of that reference would start.

    Raises
    ------
    SymtdcInputError
        With the case id, when a value is invalid (e.g. a negative mass).
    """
    try:
        applied = apply_overrides(
            case.changes,
            gains=gains,
            params=params,
            extra_names=EXTRA_NAMES,
            per_joint=True,
            broadcast=True,
            label="sweep",
        )
        extra: dict[str, Any] = {"q0": q0, "dq0": dq0, "payload": 0.0}
        q0_entries: list[tuple[Any, int | None, str]] = []
        for name, value in applied.extra.items():
            base, index = split_joint(name)
            if base not in EXTRA_NAMES:
                base, index = name, None
            if base.startswith("unmodeled_"):
                term = base.removeprefix("unmodeled_")
                um = extra.setdefault("unmodeled", {})
                if np.any(np.asarray(value, dtype=float) < 0):
                    raise ParameterError(f"sweep {name}: must be >= 0, got {value}")
                if term == "payload":
                    um[term] = (float(value),)
                else:
                    um[term] = _vector(um.get(term, (0.0,) * n), value, index, n, name)
            elif base == "q0":
                q0_entries.append((value, index, name))  # after the case's reference is known
            elif base == "dq0":
                start = extra[base] if extra[base] is not None else (0.0,) * n
                extra[base] = _vector(start, value, index, n, name)
            elif base == "reference":
                extra["reference"] = Reference.parse(str(value), n)
            elif base in ("seed", "encoder_counts"):
                count = float(value)
                if count < 0 or count != int(count):
                    raise ParameterError(f"sweep {base}: expected an integer >= 0, got {value}")
                extra[base] = int(count)
            elif base == "noise_std":
                if float(value) < 0:
                    raise ParameterError(f"sweep noise_std: must be >= 0, got {value}")
                extra["noise_std"] = float(value)
            else:  # payload
                extra["payload"] = float(value)
        for value, index, name in q0_entries:
            start = extra["q0"]
            if start is None and index is not None:
                ref = extra.get("reference") or reference
                start = (0.0,) * n if ref is None else tuple(np.asarray(ref.fn(0.0)[0]).ravel())
            extra["q0"] = _vector(start, value, index, n, name)
        new_params = applied.params
        if extra["payload"]:
            new_params = add_payload(new_params, extra["payload"])
        return CaseInputs(
            new_params,
            applied.gains,
            extra["q0"],
            extra["dq0"],
            extra.get("reference"),
            extra.get("seed"),
            extra.get("noise_std"),
            extra.get("encoder_counts"),
            unmodeled=extra.get("unmodeled"),
        )
    except SymtdcInputError as exc:
        raise type(exc)(f"case {case.id}: {exc}") from None


def nominal_values(params: Any, gains: Gains) -> dict[str, Any]:
    """Base value of every name a Monte Carlo ``scale`` can refer to."""
    return {**{k: getattr(params, k) for k in params.sizes()}, **gains.values()}
