"""Time delay estimation front end shared by the TDC family.

It owns the z fields that hold delayed torques and past measurements, and turns the
sampled measurements into the signals a TDC law needs at sample k (t = t_k, L = d h):

``ideal``
    q and dq are the true sampled values; ddq_{t-L} is the plant's acceleration at the
    end of interval [t_{k-d}, t_{k-d+1}) under tau_{k-d}, the torque applied over it
    (docs/choices.md, "The acceleration paired with τ_{t−L}"), so tau_{t-L} and
    ddq_{t-L} are a consistent pair.
``difference``
    dq_k = (q_k - q_{k-1}) / h and ddq_{t-L} = (q_{k-d+1} - 2 q_{k-d} + q_{k-d-1}) / h^2,
    the central second difference at t - L = t_{k-d}.

Memory starts at zero. With ``warm_start`` (the default) the first step fills the
measurement history from its own measurement (a ``primed`` flag in z records that it
has), so a start away from q = 0 does not see a jump of q_0 / h, and the first d pairs
(tau = 0, acceleration reading) are consistent. The torque history stays zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import casadi as ca

from symtdc import _validate as v
from symtdc.errors import ParameterError, UnknownNameError
from symtdc.layout import Field

Measurement = Literal["ideal", "difference"]
MEASUREMENTS: tuple[str, ...] = get_args(Measurement)


@dataclass(frozen=True)
class TDESignals:
    """Symbolic signals at sample k: q, dq, ddq_{t-L} and tau_{t-L}."""

    q: ca.SX
    dq: ca.SX | None
    ddq_L: ca.SX | None
    tau_L: ca.SX


@dataclass(frozen=True)
class TDEFrontEnd:
    """Delay buffers and measurement model of a TDC-family controller.

    Parameters
    ----------
    n
        Number of joints.
    h
        Sample time (s), > 0.
    delay_steps
        d >= 1 with L = d h.
    measurement
        ``"ideal"`` or ``"difference"`` (module docstring).
    warm_start
        Fill the measurement history from the first measurement (module docstring).
    velocity, acceleration
        Whether the measured velocity and the delayed acceleration reading are needed.
        A controller that takes them from the observer drops one or both, and with them
        their sensor signals and history (``TDESignals.dq`` / ``ddq_L`` are then None).
    """

    n: int
    h: float
    delay_steps: int = 1
    measurement: Measurement = "ideal"
    warm_start: bool = True
    velocity: bool = True
    acceleration: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "h", v.scalar("h", self.h, sign="positive"))
        object.__setattr__(self, "delay_steps", v.positive_int("delay_steps", self.delay_steps))
        if self.measurement not in MEASUREMENTS:
            raise UnknownNameError(
                f"measurement: unknown {self.measurement!r}; expected one of {list(MEASUREMENTS)}"
            )
        if self.n < 1:
            raise ParameterError(f"n: expected >= 1 joints, got {self.n}")

    def z_fields(self) -> tuple[Field, ...]:
        """Memory: d past torques, and past accelerations or positions."""
        n, d = self.n, self.delay_steps
        fields = [Field("tau_hist", n, d, "past torques tau_{k-1} ... tau_{k-d} (N m)")]
        if self.measurement == "ideal" and d > 1 and self.acceleration:
            fields.append(
                Field("ddq_hist", n, d - 1, "past acceleration readings, newest first (rad/s^2)")
            )
        if self.measurement == "difference" and self._q_depth:
            depth = self._q_depth
            fields.append(
                Field("q_hist", n, depth, f"past positions q_{{k-1}} ... q_{{k-{depth}}} (rad)")
            )
        if self._primes:
            fields.append(Field("primed", 1, description="1 once the history holds measurements"))
        return tuple(fields)

    @property
    def _q_depth(self) -> int:
        """Past positions the difference measurement needs: d + 1 for q̈_{t-L}, 1 for q̇."""
        if self.acceleration:
            return self.delay_steps + 1
        return 1 if self.velocity else 0

    @property
    def _primes(self) -> bool:
        if self.measurement == "difference":
            has_history = self._q_depth > 0
        else:
            has_history = self.delay_steps > 1 and self.acceleration
        return self.warm_start and has_history

    def _history(self, z: dict[str, ca.SX], y: dict[str, ca.SX]) -> dict[str, ca.SX]:
        """Measurement history as used at this step (filled from y on the first step)."""
        d = self.delay_steps
        out: dict[str, ca.SX] = {}
        if self.measurement == "ideal" and d > 1 and self.acceleration:
            out["ddq_hist"] = z["ddq_hist"]
            fill = ca.repmat(y["ddq_prev"], 1, d - 1)
        elif self.measurement == "difference" and self._q_depth:
            out["q_hist"] = z["q_hist"]
            fill = ca.repmat(y["q"], 1, self._q_depth)
        else:
            return out
        if self._primes:
            key = next(iter(out))
            out[key] = ca.if_else(z["primed"] > 0.5, out[key], fill)
        return out

    def y_fields(self) -> tuple[Field, ...]:
        """Measurements: q always; dq and ddq_prev for ``ideal`` (when needed)."""
        fields = [Field("q", self.n, description="measured position (rad)")]
        if self.measurement == "ideal" and self.velocity:
            fields.append(Field("dq", self.n, description="measured velocity (rad/s)"))
        if self.measurement == "ideal" and self.acceleration:
            fields.append(
                Field(
                    "ddq_prev", self.n, description="acceleration at the end of the last interval"
                )
            )
        return tuple(fields)

    def signals(self, z: dict[str, ca.SX], y: dict[str, ca.SX]) -> TDESignals:
        """Signals at sample k from memory z and measurements y."""
        d, h = self.delay_steps, self.h
        tau_hist = _cols(z["tau_hist"], d)
        hist = self._history(z, y)
        if self.measurement == "ideal":
            ddq_ideal = None
            if self.acceleration:
                readings = [y["ddq_prev"], *_cols(hist.get("ddq_hist"), d - 1)]
                ddq_ideal = readings[d - 1]
            dq_ideal = y["dq"] if self.velocity else None
            return TDESignals(y["q"], dq_ideal, ddq_ideal, tau_hist[d - 1])
        qs = [y["q"], *_cols(hist.get("q_hist"), self._q_depth)]
        dq = (qs[0] - qs[1]) / h if self.velocity else None
        ddq_L = (qs[d - 1] - 2 * qs[d] + qs[d + 1]) / h**2 if self.acceleration else None
        return TDESignals(y["q"], dq, ddq_L, tau_hist[d - 1])

    def update(self, z: dict[str, ca.SX], y: dict[str, ca.SX], tau: ca.SX) -> dict[str, ca.SX]:
        """Next value of each front-end z field after applying ``tau`` at sample k."""
        d = self.delay_steps
        hist = self._history(z, y)
        out = {"tau_hist": ca.horzcat(tau, *_cols(z["tau_hist"], d)[: d - 1])}
        if "ddq_hist" in hist:
            out["ddq_hist"] = ca.horzcat(y["ddq_prev"], *_cols(hist["ddq_hist"], d - 1)[: d - 2])
        if "q_hist" in hist:
            depth = self._q_depth
            out["q_hist"] = ca.horzcat(y["q"], *_cols(hist["q_hist"], depth)[: depth - 1])
        if self._primes:
            out["primed"] = ca.SX(1)
        return out

    def options(self) -> dict[str, object]:
        """Structural choices, for reports."""
        return {
            "measurement": self.measurement,
            "delay_steps": self.delay_steps,
            "h": self.h,
            "warm_start": self.warm_start,
        }


def _cols(block: ca.SX | None, count: int) -> list[ca.SX]:
    if block is None or count == 0:
        return []
    return [block[:, k] for k in range(count)]
