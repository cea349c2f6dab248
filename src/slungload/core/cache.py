"""The process's in-memory caches: one bounded, least-recently-used helper and one reset.

Builds of the flight software, on-board linearisations, the MPC's prediction models and
QP structures, the shaper's swing modes: each is expensive to make and deterministic in
its key, so a process keeps the last few. Every such cache is a :class:`BoundedCache`
(made once at import by the module that owns it, with its own ``maxsize``); the least
recently used entry goes when one more would not fit. :func:`clear_caches` empties them
all (the C libraries of :mod:`slungload.core.codegen` stay in their disk cache).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

__all__ = ["BoundedCache", "clear_caches", "caches"]

V = TypeVar("V")

_ALL: list[BoundedCache] = []


class BoundedCache(Generic[V]):
    """At most ``maxsize`` values by key, least recently used dropped first; ``name`` says
    what it holds (:func:`caches`)."""

    def __init__(self, name: str, maxsize: int) -> None:
        if maxsize < 1:
            raise ValueError(f"BoundedCache {name!r}: maxsize = {maxsize!r} must be >= 1")
        self.name, self.maxsize = name, int(maxsize)
        self._items: OrderedDict[Hashable, V] = OrderedDict()
        _ALL.append(self)

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items

    def get(self, key: Hashable) -> V | None:
        """The value under ``key`` (now the most recently used), or None."""
        hit = self._items.get(key)
        if hit is not None:
            self._items.move_to_end(key)
        return hit

    def put(self, key: Hashable, value: V) -> V:
        """Keep ``value`` under ``key`` (dropping the least recently used beyond maxsize)."""
        self._items[key] = value
        self._items.move_to_end(key)
        while len(self._items) > self.maxsize:
            self._items.popitem(last=False)
        return value

    def get_or_make(self, key: Hashable, make: Callable[[], V]) -> V:
        """The value under ``key``, made by ``make()`` and kept when it is missing."""
        hit = self.get(key)
        return self.put(key, make()) if hit is None else hit

    def clear(self) -> None:
        self._items.clear()


def caches() -> tuple[BoundedCache, ...]:
    """Every cache made in this process (by the modules imported so far)."""
    return tuple(_ALL)


def clear_caches() -> None:
    """Empty every in-memory cache of the process (compiled libraries stay on disk)."""
    for cache in _ALL:
        cache.clear()
