"""Benchmarks of the core, and the suite behind ``symtdc bench``: medians, ratios, one run.

1. The paper's 10 s scenario (1 kHz, RK4 x 4) for conventional TDC and the velocity-free
   control: (a) a per-sample Python loop calling the controller, plant and reference
   Functions; (b) the chunked ``mapaccum`` horizon in CasADi's VM; (c) the compiled,
   cached horizon (its compile time reported apart).
2. Batch throughput: Monte Carlo runs of the 10 s scenario on all cores, compile included.
3. Scaling: against horizon length (fitted exponent), number of links, and batch size.
4. Memory: peak RSS of a 10 s run with full traces, and of a 1 h run with decimated logs.

The machine is shared, so compare the ratios, not the seconds, between runs.

Modules: :mod:`~symtdc.benchmark.scenario` (1), :mod:`~symtdc.benchmark.scaling` (2, 3),
:mod:`~symtdc.benchmark.memory` (4), :mod:`~symtdc.benchmark.suite` (all of them, the
table and plots), :mod:`~symtdc.benchmark.models` (the symbolic build cost of the arm,
``python -m symtdc.benchmark.models``). The LMI tools and the C generator keep theirs
in their own packages (``python -m symtdc.lmi.benchmark``,
``python -m symtdc.codegen.benchmark``), since the core does not import them.
"""

from symtdc.benchmark.common import machine
from symtdc.benchmark.suite import render_markdown, run_suite

__all__ = ["machine", "render_markdown", "run_suite"]
