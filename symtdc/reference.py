"""Desired trajectories as CasADi expressions of t.

A :class:`Reference` wraps ``r(t) -> (qd, dqd, ddqd)``; the derivatives are taken
symbolically, so a user only writes q_d(t).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtdc.errors import DimensionError, ParameterError

#: Names allowed in a reference written as text (``--reference``).
_TEXT_NAMESPACE: dict[str, object] = {
    "pi": math.pi,
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "exp": ca.exp,
    "log": ca.log,
    "sqrt": ca.sqrt,
    "tanh": ca.tanh,
    "atan": ca.atan,
    "fmin": ca.fmin,
    "fmax": ca.fmax,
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

    def first_nonfinite(self, h: float, samples: int, block: int = 100_000) -> float | None:
        """The first sample time t = k h (k < ``samples``) where q_d, its velocity or its
        acceleration is not finite, or None when all are finite over the horizon.

        Evaluated block by block on the sample grid (the controller sees the reference at
        the samples only), so memory stays bounded for any horizon.
        """
        block = max(1, min(block, samples))
        mapped = self.fn.map(block)
        for k0 in range(0, samples, block):
            t = (k0 + np.arange(block)) * h
            outs = [np.asarray(x) for x in mapped(t)]
            ok = np.all([np.isfinite(x).all(axis=0) for x in outs], axis=0)
            ok[max(0, samples - k0) :] = True  # past the horizon (last, partial block)
            if not ok.all():
                return float((k0 + int(np.argmin(ok))) * h)
        return None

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
        fn = ca.Function("reference", [t], [qd, dqd, ddqd], ["t"], ["qd", "dqd", "ddqd"])
        return cls(fn, text)

    @classmethod
    def from_callable(cls, n: int, fun: Callable[[ca.SX], object], text: str = "") -> Reference:
        """Build from a Python function of t returning n expressions."""
        t = ca.SX.sym("t")
        qd = ca.vec(ca.vertcat(*_as_list(fun(t))))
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
        parts = [p.strip() for p in text.split(";") if p.strip()]
        if not parts or len(parts) not in (1, n):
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


def _as_list(value: object) -> list[object]:
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]
