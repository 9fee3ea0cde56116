"""Run batches here or on Dask (:class:`Workers`), and stop cleanly when interrupted.

``serial`` and ``thread`` run each batch in this process; ``process`` runs batches on a
pool of worker processes; ``dask`` on a cluster. Workers ignore SIGINT (the terminal
sends Ctrl-C to the whole process group; the main process decides) and, on Linux, die
with the main process even when it is killed with SIGKILL. On an interrupt the main
process cancels the batches not yet started and kills the workers at once: a batch in
flight is lost, every finished batch is already on disk.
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
from typing import Any, TypeVar

from symtdc.errors import ParameterError

T = TypeVar("T")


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


def check_backend(label: str, backend: str, known: Sequence[str], scheduler: str | None) -> None:
    """Refuse an unknown backend, and ``dask`` without a scheduler (one-line errors)."""
    if backend not in known:
        raise ParameterError(f"{label} backend: unknown {backend!r}; expected one of {list(known)}")
    if backend == "dask" and not scheduler:
        raise ParameterError(f"{label}: backend 'dask' needs a scheduler address (--scheduler)")


class Workers(contextlib.AbstractContextManager):  # type: ignore[type-arg]
    """Where batches run, for sweeps and tuning alike: ``serial`` or ``thread`` (in this
    process), ``process`` (a pool of worker processes, kept open until :meth:`close`) or
    ``dask`` (a client of the cluster at ``scheduler``).

    ``workers`` is the pool's size; with Dask, the cluster's count of workers.
    """

    def __init__(self, backend: str, workers: int, scheduler: str | None = None) -> None:
        self.backend, self.workers = backend, workers
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None
        if backend == "dask":  # the workers need symtdc; each compiles into its own cache
            try:
                from distributed import Client
            except ImportError:
                raise ParameterError(
                    "--scheduler: needs Dask distributed; pip install 'symtdc[dask]'"
                ) from None
            try:
                self._client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ParameterError(
                    f"--scheduler: cannot reach a Dask scheduler at {scheduler} ({exc})"
                ) from None
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def run(
        self,
        fn: Callable[..., T],
        calls: Sequence[tuple[Any, ...]],
        finished: Callable[[T], None] | None = None,
    ) -> list[T]:
        """``fn(*args)`` of every ``args`` in ``calls``, in their order; ``finished`` is
        handed each result as it completes. An interrupt or a failed call stops the
        process pool's workers at once (none outlives it) and the calls not started."""
        done = finished or (lambda _r: None)
        if self.backend in ("serial", "thread"):
            out = []
            for args in calls:
                out.append(fn(*args))
                done(out[-1])
            return out
        if self.backend == "dask":
            import distributed

            futures = [self._client.submit(fn, *args, pure=False) for args in calls]
            for fut in distributed.as_completed(futures):
                done(fut.result())
            return [f.result() for f in futures]
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers, initializer=_worker_init, initargs=(os.getpid(),)
            )
        jobs: list[Future[T]] = []
        try:
            jobs = [self._pool.submit(fn, *args) for args in calls]
            for f in as_completed(jobs):
                done(f.result())
        except BaseException:
            _stop(self._pool, jobs)
            self._pool = None
            raise
        return [f.result() for f in jobs]

    def close(self) -> None:
        """Shut the process pool down, or close the Dask client."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __exit__(self, *exc: object) -> None:
        self.close()
