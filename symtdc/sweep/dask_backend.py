"""Connect to an existing Dask distributed cluster, where sweeps and tuning run batches.

:class:`symtdc.sweep.local.Workers` submits one task per batch, each calling
:func:`symtdc.sweep.runner.run_batch` on a worker. The workers need symtdc installed;
with ``compiled`` they compile (or find in their cache) the same library the client
would, since the cache key depends only on the Function and the compiler.
"""

from __future__ import annotations

from typing import Any

from symtdc.errors import ParameterError


def connect(scheduler: str) -> Any:
    """A Dask client of the cluster at ``scheduler``, or a one-line input error.

    Raises
    ------
    ParameterError
        Dask distributed is not installed, or no scheduler answers at ``scheduler``.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError(
            "--scheduler: needs Dask distributed; pip install 'symtdc[dask]'"
        ) from None
    try:
        return Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise ParameterError(
            f"--scheduler: cannot reach a Dask scheduler at {scheduler} ({exc})"
        ) from None
