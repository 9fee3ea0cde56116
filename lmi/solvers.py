"""Solver selection and one solve with timing and an honest status.

Only conic solvers that take semidefinite constraints through cvxpy are accepted. A solver
name is checked against that list and against what is installed before any program is
built. When a solve fails, the checks retry it (another formulation, then another solver
of :func:`fallback_solvers`) before they call a condition undecided; :func:`failed_info`
records a failed attempt beside the others.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import cvxpy as cp

from symtdc._outputs import json_name, record
from symtdc.errors import UnknownNameError
from symtdc.lmi.errors import SolverError

#: cvxpy solvers that accept the semidefinite constraints of Lemma 1
SDP_SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS", "MOSEK", "CVXOPT", "COPT", "SDPA")
DEFAULT_SOLVER = "CLARABEL"

#: solver options: tight tolerances; SCS is a first-order method and needs more iterations
_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000},
}

_ACCURATE = {cp.OPTIMAL, cp.INFEASIBLE}
_INACCURATE = {cp.OPTIMAL_INACCURATE, cp.INFEASIBLE_INACCURATE}


def available_solvers() -> tuple[str, ...]:
    """The SDP solvers of :data:`SDP_SOLVERS` that are installed."""
    installed = set(cp.installed_solvers())
    return tuple(s for s in SDP_SOLVERS if s in installed)


def check_solver(name: object) -> str:
    """Validate a solver name (case-insensitive) and return it in upper case.

    Raises
    ------
    UnknownNameError
        If it is not an SDP solver cvxpy knows, or not installed.
    """
    if not isinstance(name, str):
        raise UnknownNameError(f"solver: expected a name such as 'CLARABEL', got {name!r}")
    up = name.upper()
    avail = available_solvers()
    if up not in SDP_SOLVERS:
        raise UnknownNameError(
            f"solver: unknown or not an SDP solver {name!r}; installed SDP solvers: {list(avail)}"
        )
    if up not in avail:
        raise UnknownNameError(
            f"solver: {up} is not installed; installed SDP solvers: {list(avail)}"
        )
    return up


def fallback_solvers(solver: str) -> tuple[str, ...]:
    """``solver``, then the other installed SDP solvers to retry a failed solve with:
    CLARABEL (interior point) and SCS (first order, installed with cvxpy) first, as the
    two methods fail on different problems."""
    order = [solver, *(s for s in ("CLARABEL", "SCS") if s != solver)]
    avail = set(available_solvers())
    return tuple(s for s in dict.fromkeys(order) if s in avail)


@dataclass(frozen=True)
class SolveInfo:
    """One solve: the solver, its status and its times.

    Attributes
    ----------
    what
        The problem solved (``"min R"``, ...).
    solver, status
        As cvxpy reports them.
    accurate
        False for cvxpy's ``*_inaccurate`` statuses.
    solve_time
        Time the solver reports for itself (s), or the wall time of the call when it
        reports none.
    wall_time
        Wall time of ``problem.solve`` including cvxpy's compilation (s).
    iterations
        Solver iterations, when reported.
    """

    what: str = json_name("problem")
    solver: str
    status: str
    accurate: bool
    solve_time: float = json_name("solve_time_s")
    wall_time: float = json_name("wall_time_s")
    iterations: int | None

    #: Plain-JSON view
    as_dict = record


#: solvers whose C library prints on the process's stdout itself when it fails (SCS:
#: "ERROR: SCS could not solve the linear system ..."), whatever ``verbose`` says
_NATIVE_OUTPUT = frozenset({"SCS"})


@contextlib.contextmanager
def _native_output_kept(solver: str) -> Iterator[None]:
    """Keep what the solver's C library prints (file descriptors 1 and 2) out of the
    user's terminal: a failure is reported by the status or by :class:`SolverError`."""
    if solver not in _NATIVE_OUTPUT:
        yield
        return
    fds = []
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
            fds.append(stream.fileno())
        except (AttributeError, OSError, ValueError):  # captured, no descriptor: skip
            continue
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "wb") as sink:
            for fd in fds:
                os.dup2(sink.fileno(), fd)
            try:
                yield
            finally:
                _flush_c_streams()  # what C buffered goes to the sink, not to the terminal
                for fd, old in zip(fds, saved, strict=True):
                    os.dup2(old, fd)
    finally:
        for old in saved:
            os.close(old)


def _flush_c_streams() -> None:
    """fflush(NULL): the C library's buffered stdout and stderr, written now."""
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to reach (not POSIX)
        pass


def solve(problem: cp.Problem, solver: str, what: str) -> SolveInfo:
    """Solve ``problem``; return its info for optimal or infeasible outcomes.

    Raises
    ------
    SolverError
        If the solver raises, stops at a limit, or reports anything but optimal or
        infeasible (accurate or not).
    """
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(), _native_output_kept(solver):
            # the status is reported, not warned about
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=solver, **_OPTIONS.get(solver, {}))
    except cp.error.SolverError as exc:
        raise SolverError(f"{what}: solver {solver} failed{_why(exc)}", solver, None) from exc
    except ValueError as exc:  # cvxpy refuses data with NaN or inf (an overflow upstream)
        raise SolverError(f"{what}: solver {solver} not run: {exc}", solver, None) from exc
    wall = time.perf_counter() - t0
    status = str(problem.status)
    if status not in _ACCURATE | _INACCURATE:
        raise SolverError(f"{what}: solver {solver} returned status {status!r}", solver, status)
    stats = problem.solver_stats
    st = getattr(stats, "solve_time", None)
    iters = getattr(stats, "num_iters", None)
    return SolveInfo(
        solver=solver,
        status=status,
        accurate=status in _ACCURATE,
        solve_time=float(st) if st is not None else wall,
        wall_time=wall,
        iterations=int(iters) if iters is not None else None,
        what=what,
    )


def _why(exc: Exception) -> str:
    """cvxpy's message without its advice to the caller ("Try another solver, or solve
    with verbose=True ..."): the checks try another solver themselves."""
    text = str(exc).split(" Try another solver")[0].strip()
    generic = text == "" or text.endswith("' failed.")  # "Solver 'SCS' failed."
    return "" if generic else f": {text}"


def failed_info(exc: SolverError, what: str) -> SolveInfo:
    """The :class:`SolveInfo` of a solve that raised ``exc``: status ``"failed"`` (or the
    status the solver stopped with), not accurate."""
    return SolveInfo(
        solver=exc.solver,
        status=exc.status or "failed",
        accurate=False,
        solve_time=0.0,
        wall_time=0.0,
        iterations=None,
        what=what,
    )
