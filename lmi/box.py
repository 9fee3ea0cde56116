"""The state box of C̄ when none is given: the box the experiment's run visits.

C̄ (lmi/lipschitz.py) holds only over the box it was computed for, and for F = ``model`` it
grows fast with the velocity half-width (the printed C12 has q̇1 q̇2, so ∂F/∂q̇̂ is
quadratic in q̇̂). A box much wider than the run makes C̄ so large that no gains exist; a
box narrower than the run makes the certificate a claim about states the run leaves. So
the default box is derived from the reference the run tracks (``--reference``, the text
syntax of ``symtdc simulate``) over its horizon:

    q_max_i  = Q_MARGIN  · max_t |q_d,i(t)|,
    dq_max_i = DQ_MARGIN · max_t |q̇_d,i(t)|,     t in [0, time] at the step h,

each at least :data:`FLOOR`. The margins are measured (docs/lmi.md §13): in the paper's
scenario (q̇(0) = 0 against q̇_d(0) = 2π) the designed observer's F = model input
x̂2 + T q reaches 1.58 max |q̇_d| on joint 1 in the start transient, and q reaches
1.12 max |q_d|.
"""

from __future__ import annotations

import numpy as np

from symtdc import _validate as v
from symtdc import defaults
from symtdc.errors import ParameterError
from symtdc.reference import Reference

#: q_max = Q_MARGIN max |q_d| (the run's q overshoots max |q_d| by 12 %)
Q_MARGIN = 1.2
#: dq_max = DQ_MARGIN max |q̇_d| (the start transient reaches 1.58 max |q̇_d|)
DQ_MARGIN = 1.6
#: smallest half-width (rad, rad/s), for a constant reference
FLOOR = 0.1


def reference_box(
    reference: Reference | str = defaults.REFERENCE,
    n: int = defaults.LINKS,
    *,
    time: float = defaults.TIME,
    h: float = defaults.H,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The box (q_max, dq_max) per joint for a reference tracked over [0, time].

    Parameters
    ----------
    reference
        A :class:`~symtdc.reference.Reference`, or its text (``"sin(2*pi*t)"``).
    n
        Number of joints (for a text reference).
    time, h
        Horizon and step at which q_d and q̇_d are sampled (s).

    Returns
    -------
    tuple
        (q_max, dq_max), one value per joint.

    Raises
    ------
    ParameterError, DimensionError
        A bad reference, horizon or step.
    """
    time = v.scalar("time", time, sign="positive")
    h = v.scalar("h", h, sign="positive")
    ref = Reference.parse(reference, n) if isinstance(reference, str) else reference
    m = int(np.floor(time / h)) + 1
    t = np.linspace(0.0, (m - 1) * h, m)
    qd, dqd, _ = ref.fn.map(m)(t[None, :])
    qd, dqd = np.abs(np.asarray(qd.full())), np.abs(np.asarray(dqd.full()))
    if not (np.all(np.isfinite(qd)) and np.all(np.isfinite(dqd))):
        raise ParameterError(
            f"reference: {ref.text!r} or its derivative is not finite on [0, {time:g}] s"
        )
    q_max = np.maximum(Q_MARGIN * qd.max(axis=1), FLOOR)
    dq_max = np.maximum(DQ_MARGIN * dqd.max(axis=1), FLOOR)
    return tuple(float(x) for x in q_max), tuple(float(x) for x in dq_max)
