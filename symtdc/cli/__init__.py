"""The ``symtdc`` command line: the only code that imports every part of the toolkit.

``main`` (simulate, paper, model check), ``batch`` (sweep, bench), ``lmi`` and
``codegen`` each add their subcommands; ``args`` holds the shared argument types.
"""

import os

# BLAS on one thread unless the user says otherwise, set before numpy is first imported:
# the toolkit's matrices have at most a few dozen rows, for which OpenBLAS's thread pool
# costs more to start (about 50 ms of every command's start-up here) than it saves, and
# sweep and tuning workers (which inherit it) would otherwise oversubscribe the cores
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
