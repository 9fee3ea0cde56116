"""Exceptions of the LMI tools.

Bad input raises the domain errors of :mod:`symtdc.errors` (``ParameterError``,
``DimensionError``, ``UnknownNameError``; CLI exit code 2) before any solver runs. What can
only go wrong once a solver runs is a :class:`SolverError` (a :class:`RuntimeError`; CLI
exit code 1).
"""

from __future__ import annotations


class SolverError(RuntimeError):
    """A convex solver failed, hit a limit, or returned a solution that does not verify.

    Parameters
    ----------
    message
        What happened.
    solver
        Solver name (``"CLARABEL"``, ``"SCS"``, ...).
    status
        The solver status as cvxpy reports it, or ``None`` when the solver raised.
    report
        For a check that could not decide: its report, with the decided conditions and
        the undecided ones (``verdict == "undecided"``); else ``None``.
    """

    def __init__(
        self, message: str, solver: str = "", status: str | None = None, report: object = None
    ) -> None:
        super().__init__(message)
        self.solver = solver
        self.status = status
        self.report = report
