"""Where each sensor signal of the contract's vocabulary comes from in a closed loop.

The simulator (``symtdc.simulation.loop``) fills y by name from the plant; the replay
recorder and the processor-in-the-loop program do the same, from this one table: the
closed-loop state is s = (x, a_prev, z) with x = (q, dq).
"""

from __future__ import annotations

from symtdc.codegen.errors import CodegenError
from symtdc.controllers.base import SENSOR_SIGNALS, Controller

#: sensor name -> (source, offset in units of n): x = (q, dq), a = the acceleration reading
SENSOR_SOURCES: dict[str, tuple[str, int]] = {
    "q": ("x", 0),
    "dq": ("x", 1),
    "ddq_prev": ("a", 0),
}


def sensor_plan(controller: Controller) -> list[tuple[int, str, int]]:
    """For each entry of y: (index in y, source ``x`` or ``a``, index in the source).

    Raises
    ------
    CodegenError
        For a sensor this module does not know how to read.
    """
    n = controller.n
    plan = []
    for f in controller.y_layout.fields:
        if f.name not in SENSOR_SOURCES:
            known = sorted(set(SENSOR_SIGNALS) & set(SENSOR_SOURCES))
            raise CodegenError(
                f"{controller.name}: sensor {f.name!r} has no source in codegen.sensors "
                f"(known: {known})"
            )
        src, block = SENSOR_SOURCES[f.name]
        start = controller.y_layout.slice(f.name).start
        plan += [(start + i, src, block * n + i) for i in range(f.size)]
    return plan
