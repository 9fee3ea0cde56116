"""``symtdc paper``: Table 1, Figures 2–13, the ablation, Remark 4 and a noise study.

:func:`reproduce` runs everything deterministically and writes into one directory. Each
artefact is written as soon as its runs are done (and report.md rewritten), so a failure
late in the run keeps what was written before it. The run is in
:mod:`~symtdc.reproduction.paper`.
"""

from symtdc.reproduction.paper import MAIN, Reproduction, reproduce

__all__ = ["MAIN", "Reproduction", "reproduce"]
