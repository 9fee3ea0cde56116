"""Run sweep batches on an existing Dask distributed cluster.

One task per batch, each calling :func:`symtdc.sweep.runner.run_batch` on a worker. The
workers need symtdc installed; with ``compiled`` they compile (or find in their cache)
the same library the client would, since the cache key depends only on the Function and
the compiler.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from symtdc.errors import ParameterError
from symtdc.experiment import Experiment
from symtdc.sweep.runner import Row, run_batch
from symtdc.sweep.spec import Case


def run_on_dask(
    scheduler: str,
    base: Experiment,
    batches: Sequence[list[Case]],
    cache: str | None,
    finished: Callable[[list[Row]], None],
) -> None:
    """Submit every batch to the cluster at ``scheduler`` and hand back rows as they come."""
    client = connect(scheduler)  # a one-line error without distributed or a scheduler
    from distributed import as_completed

    try:
        futures = [client.submit(run_batch, base, b, cache=cache, pure=False) for b in batches]
        for fut in as_completed(futures):
            finished(fut.result())
    finally:
        client.close()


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
