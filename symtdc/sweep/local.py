"""Run batches on this machine, and stop cleanly when interrupted.

``serial`` and ``thread`` run each batch in this process; ``process`` runs batches on a
pool of worker processes. Workers ignore SIGINT (the terminal sends Ctrl-C to the whole
process group; the main process decides) and, on Linux, die with the main process even
when it is killed with SIGKILL. On an interrupt the main process cancels the batches not
yet started and kills the workers at once: a batch in flight is lost, every finished
batch is already on disk.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from types import FrameType
from typing import Any

from symtdc.experiment import Experiment
from symtdc.sweep.runner import Row, run_batch
from symtdc.sweep.spec import Case

Finished = Callable[[list[Row]], None]


class Interrupts:
    """SIGINT and SIGTERM raise :class:`KeyboardInterrupt`, but never inside
    :meth:`critical`: there they wait until the block ends.

    Only in the main thread (where Python delivers signals); a signal whose handler is
    not Python's default (e.g. ignored by ``nohup``) is left alone.
    """

    def __init__(self) -> None:
        self.depth = 0
        self.pending = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for sig, default in (
                (signal.SIGINT, signal.default_int_handler),
                (signal.SIGTERM, signal.SIG_DFL),
            ):
                if signal.getsignal(sig) is default:
                    self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.depth:
            self.pending = True
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def critical(self) -> Iterator[None]:
        """A block a signal does not cut (a table write)."""
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
            if not self.depth and self.pending:
                self.pending = False
                raise KeyboardInterrupt


def _worker_init(parent: int | None = None) -> None:
    """In each worker: ignore Ctrl-C, and die with the main process (Linux; also when it
    died before this line ran: ``parent`` is its pid)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
        if parent is not None and os.getppid() != parent:
            os._exit(1)  # the main process is already gone


def _stop(pool: ProcessPoolExecutor, futures: Sequence[Future]) -> None:  # type: ignore[type-arg]
    """Cancel what has not started and kill the workers (no public API before 3.14)."""
    for f in futures:
        f.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(OSError, AttributeError):
            p.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(OSError, AttributeError, AssertionError):
            p.join(5)


def run_local(
    backend: str,
    base: Experiment,
    batches: Sequence[list[Case]],
    cache: str | None,
    workers: int,
    finished: Finished,
) -> None:
    """Run ``batches`` on ``backend`` (``serial``, ``thread``, ``process``), handing each
    batch's rows to ``finished`` as it completes."""
    if backend in ("thread", "serial"):
        threads = workers if backend == "thread" else 1
        for b in batches:
            finished(run_batch(base, b, cache=cache, threads=threads))
        return
    pool = ProcessPoolExecutor(workers, initializer=_worker_init, initargs=(os.getpid(),))
    futures: list[Future] = []  # type: ignore[type-arg]
    try:
        futures = [pool.submit(run_batch, base, b, cache=cache) for b in batches]
        for f in as_completed(futures):
            finished(f.result())
    except BaseException:
        _stop(pool, futures)
        raise
    pool.shutdown()
