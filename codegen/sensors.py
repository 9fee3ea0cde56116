"""How the C programs of the generator fill y, from the sensor table.

The sensor table (:data:`symtdc.layout.SENSORS`) says which field of the closed-loop
state each sensor reads. The replay and processor-in-the-loop programs keep the plant
part of that state in two C arrays: ``x`` holds the plant state (:func:`plant_layout`,
x = (q, dq)) and ``a`` the acceleration reading a_prev.
"""

from __future__ import annotations

from symtdc.codegen.errors import CodegenError
from symtdc.controllers.base import Controller
from symtdc.layout import SENSORS, plant_layout

#: C array -> the closed-loop state fields it holds, in order
C_ARRAYS: dict[str, tuple[str, ...]] = {"x": plant_layout(1).names, "a": ("a_prev",)}


def sensor_plan(controller: Controller) -> list[tuple[int, str, int]]:
    """For each entry of y: (index in y, C array ``x`` or ``a``, index in that array).

    Raises
    ------
    CodegenError
        For a sensor whose state field no C array holds.
    """
    n = controller.n
    plan = []
    for f in controller.y_layout.fields:
        state = SENSORS[f.name].state if f.name in SENSORS else None
        where = [(arr, fields.index(state)) for arr, fields in C_ARRAYS.items() if state in fields]
        if not where:
            known = sorted(
                s.name for s in SENSORS.values() if any(s.state in v for v in C_ARRAYS.values())
            )
            raise CodegenError(
                f"{controller.name}: sensor {f.name!r} has no source in codegen.sensors "
                f"(known: {known})"
            )
        arr, block = where[0]
        start = controller.y_layout.slice(f.name).start
        plan += [(start + i, arr, block * n + i) for i in range(f.size)]
    return plan
