"""In-process caches keyed by values, one class for all of them.

A :class:`Memo` maps a hashable key built from values (names, numbers, tuples, the
SHA-256 of a serialized Function) to something costly to build: a CasADi Function, a
loaded library, a thread pool. Keys are never ``id()`` of an object: an id is reused once
its object is freed, so a cache keyed by it can hand back the thing built for another
object. Each memo holds at most ``maxsize`` entries and drops the least recently used
one first; lookups are safe from several threads. Every memo registers itself, so
:func:`clear_all` empties them all (for tests, or to free memory).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")

_ALL: list[Memo] = []  # type: ignore[type-arg]


class Memo(Generic[V]):
    """A bounded least-recently-used cache keyed by values.

    Parameters
    ----------
    name
        What it holds, for messages.
    maxsize
        The most entries kept; the least recently used one is dropped first.
    """

    def __init__(self, name: str, maxsize: int = 16) -> None:
        if maxsize < 1:
            raise ValueError(f"Memo {name!r}: maxsize must be >= 1, got {maxsize}")
        self.name, self.maxsize = name, maxsize
        self._data: OrderedDict[Hashable, V] = OrderedDict()
        self._lock = threading.RLock()
        _ALL.append(self)

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        """The entry of ``key``, built by ``build()`` on a miss (outside the lock)."""
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key]
        value = build()
        with self._lock:
            if key in self._data:  # another thread built it meanwhile: keep one
                self._data.move_to_end(key)
                return self._data[key]
            self._data[key] = value
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)
            return value

    def peek(self, key: Hashable) -> V | None:
        """The entry of ``key`` if cached, else None; does not build."""
        with self._lock:
            return self._data.get(key)

    def drop(self, key: Hashable) -> None:
        """Forget ``key`` (nothing happens when it is absent)."""
        with self._lock:
            self._data.pop(key, None)

    def clear(self) -> None:
        """Forget every entry."""
        with self._lock:
            self._data.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._data)

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._data


def clear_all() -> None:
    """Empty every memo."""
    for memo in _ALL:
        memo.clear()


__all__ = ["Memo", "clear_all"]
