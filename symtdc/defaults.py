"""The paper's scenario (section 5), declared once: what every command starts from.

The option fields (:class:`symtdc.simulation.SimSettings`, :class:`symtdc.experiment.
Experiment`), the controllers' build options, the observer's sampling, the LMI box and
the commands beside ``simulate`` (``lmi``, ``tde``, ``paper``, ``study``, ``model check``,
``codegen --pil-time``) read their defaults here.
"""

from __future__ import annotations

#: sample time h (s): 1 ms, the delay L = h of eq. (6)
H = 1e-3
#: horizon of a run (s)
TIME = 10.0
#: joints of the paper's arm, eq. (48)
LINKS = 2
#: the reference q_d(t) on every joint, as ``--reference`` takes it
REFERENCE = "sin(2*pi*t)"
