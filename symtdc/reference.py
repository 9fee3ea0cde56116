"""Desired trajectories as CasADi expressions of t.

A :class:`Reference` wraps ``r(t) -> (qd, dqd, ddqd)``; the derivatives are taken
symbolically, so a user only writes q_d(t).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from symtdc.errors import DimensionError, ParameterError, UnsupportedOperationError
from symtdc.instructions import NUMPY, Program, program

#: Names allowed in a reference written as text (``--reference``): pi, and CasADi's
#: functions of these names.
_TEXT_NAMESPACE: dict[str, object] = {"pi": math.pi} | {
    name: getattr(ca, name)
    for name in ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "atan", "fmin", "fmax")
}


@dataclass(frozen=True)
class Reference:
    """A desired trajectory for n joints.

    Attributes
    ----------
    fn
        ``casadi.Function`` ``t -> (qd, dqd, ddqd)``.
    text
        Human-readable form, for reports.
    """

    fn: ca.Function
    text: str

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.fn.size1_out(0))

    def sample(self, t: np.ndarray) -> np.ndarray:
        """(3 n, N) array of q_d, q̇_d, q̈_d at the times t (shape (N,)).

        The expression is evaluated by numpy, one array operation per instruction of
        ``fn`` over all the times at once (:meth:`symtdc.instructions.Program.evaluate`):
        20 to 100 times faster than a ``Function.map`` over a 1000-sample chunk.
        """
        t = np.asarray(t, dtype=float).ravel()
        if self._program is None:  # an operation numpy does not mirror: CasADi's own map
            return np.vstack([np.asarray(a) for a in self.fn.map(t.size)(t.reshape(1, -1))])
        return np.vstack(self._program.evaluate([t.reshape(1, -1)]))

    @cached_property
    def _program(self) -> Program | None:
        """``fn``'s instruction list, read once per Reference and checked for numpy
        (:meth:`symtdc.instructions.Program.evaluate` applies each operation to whole
        arrays: CasADi's arithmetic, but numpy's and the C library's elementary functions
        may differ in the last bit); None when ``fn`` is not an SX Function of one scalar
        input or uses an operation numpy does not mirror."""
        if self.fn.n_in() != 1 or self.fn.nnz_in(0) != 1:
            return None
        try:
            code = program(self.fn)
            code.require(NUMPY, "numpy", UnsupportedOperationError)
        except UnsupportedOperationError:
            return None
        return code

    @classmethod
    def from_expression(cls, t: ca.SX, qd: ca.SX, text: str = "user expression") -> Reference:
        """Build from an SX expression ``qd`` of the scalar symbol ``t``."""
        if not (isinstance(t, ca.SX) and t.is_symbolic() and t.numel() == 1):
            raise ParameterError("reference: t must be a scalar casadi.SX symbol")
        qd = ca.vec(ca.SX(qd))
        free = [s for s in ca.symvar(qd) if not ca.is_equal(s, t)]
        if free:
            raise ParameterError(f"reference: expression depends on symbols other than t: {free}")
        dqd = ca.jacobian(qd, t)
        ddqd = ca.jacobian(dqd, t)
        # dense outputs: the derivative of a constant (a set point) or of a ramp is a
        # structural zero, which a sparse output would drop; every consumer (numpy
        # sampling, the C drivers, the generated kernels) reads n values per output
        outs = [ca.densify(e) for e in (qd, dqd, ddqd)]
        fn = ca.Function("reference", [t], outs, ["t"], ["qd", "dqd", "ddqd"])
        return cls(fn, text)

    @classmethod
    def from_callable(cls, n: int, fun: Callable[[ca.SX], object], text: str = "") -> Reference:
        """Build from a Python function of t returning n expressions."""
        t = ca.SX.sym("t")
        out = fun(t)
        qd = ca.vec(ca.vertcat(*(out if isinstance(out, (list, tuple)) else [out])))
        if qd.numel() == 1 and n > 1:
            qd = ca.repmat(qd, n, 1)
        if qd.numel() != n:
            raise DimensionError(f"reference: expected {n} joint expressions, got {qd.numel()}")
        return cls.from_expression(t, qd, text or "callable")

    @classmethod
    def sine(cls, n: int, amplitude: float = 1.0, frequency: float = 1.0) -> Reference:
        """q_d,i = A sin(2 pi f t) on every joint; the paper's is A = 1, f = 1 Hz."""
        return cls.from_callable(
            n,
            lambda t: amplitude * ca.sin(2 * ca.pi * frequency * t),
            f"{amplitude:g}*sin(2*pi*{frequency:g}*t)",
        )

    @classmethod
    def parse(cls, text: str, n: int) -> Reference:
        """Parse text such as ``"sin(2*pi*t)"`` or ``"sin(2*pi*t); 0.5*cos(t)"``.

        One expression applies to every joint; otherwise give one per joint separated by
        ``;``. Only t, pi and the functions in ``_TEXT_NAMESPACE`` are allowed.
        """
        parts = [p.strip() for p in text.split(";")]
        if len(parts) > 1 and not all(parts):
            empty = [i + 1 for i, p in enumerate(parts) if not p]
            raise ParameterError(
                f"--reference: expression {empty[0]} of {len(parts)} in {text!r} is empty; "
                "give one expression for every joint, or one for all, separated by ';'"
            )
        if not parts[0]:
            raise ParameterError(
                "--reference: no expression given; write q_d as an expression of t, "
                "e.g. 'sin(2*pi*t)' or '0.5' (a set point)"
            )
        if len(parts) not in (1, n):
            raise DimensionError(
                f"--reference: expected 1 or {n} expressions separated by ';', "
                f"got {len(parts)} in {text!r}"
            )
        t = ca.SX.sym("t")
        exprs = []
        for part in parts:
            if "__" in part:
                raise ParameterError(f"--reference: '__' is not allowed in {part!r}")
            try:
                value = ca.SX(eval(part, {"__builtins__": {}}, {**_TEXT_NAMESPACE, "t": t}))
            except Exception as exc:
                raise ParameterError(
                    f"--reference: cannot parse {part!r} as an expression of t ({exc}); "
                    f"allowed names: t, {', '.join(sorted(_TEXT_NAMESPACE))}"
                ) from None
            if value.numel() != 1:
                raise DimensionError(
                    f"--reference: {part!r} gives {value.numel()} values; each ';'-separated "
                    "expression must be one scalar expression of t"
                )
            exprs.append(value)
        qd = ca.vertcat(*exprs)
        if qd.numel() == 1 and n > 1:
            qd = ca.repmat(qd, n, 1)
        return cls.from_expression(t, qd, text)


def check_range(reference: Reference, h: float, samples: int, limit: float) -> None:
    """Refuse a reference a run cannot track within its divergence test: q_d, q̇_d or q̈_d
    not finite at a sample t = k h (k < ``samples``), or |q_d| or |q̇_d| beyond ``limit``
    (rad, rad/s), where the simulator calls a run diverged.

    Evaluated on the sample grid (the controller sees the reference at the samples only),
    100,000 samples at a time, so memory stays bounded for any horizon.

    Raises
    ------
    ParameterError
        Naming the first such sample and what is wrong there.
    """
    n, shown = reference.n, f"reference (--reference): q_d(t) = {reference.text!r}"
    horizon = f"inside the horizon 0 .. {samples * h:g} s"
    block = max(1, min(100_000, samples))
    for k0 in range(0, samples, block):
        t = (k0 + np.arange(min(block, samples - k0))) * h
        with np.errstate(all="ignore"):  # non-finite values are what is looked for
            R = reference.sample(t)
            finite = np.isfinite(R).all(axis=0)
            within = (np.abs(R[: 2 * n]) <= limit).all(axis=0)
        ok = finite & within
        if ok.all():
            continue
        j = int(np.argmin(ok))
        at = float((k0 + j) * h)
        if not finite[j]:
            raise ParameterError(
                f"{shown} or its derivatives are not finite at t = {at:g} s, {horizon}"
            )
        row = int(np.argmax(np.abs(R[: 2 * n, j]) > limit))
        what, unit = ("q_d", "rad") if row < n else ("dq_d/dt", "rad/s")
        raise ParameterError(
            f"{shown} has {what} = {float(R[row, j]):g} {unit} on joint {row % n + 1} at "
            f"t = {at:g} s ({horizon}), beyond the divergence limit {limit:g} (|q| rad, "
            "|dq| rad/s) past which a run counts as diverged"
        )
