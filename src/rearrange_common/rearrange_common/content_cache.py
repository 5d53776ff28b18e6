"""A small least-recently-used cache keyed by the contents of numpy arrays.

Within one planning step the coordinator sends the actor the same observation again and
again (a refused decision moves nothing, so the next spot or object is tried on the same
points), and the actor rebuilt the same height maps from it every time: in a crowded
tabletop-6 episode, 124 decisions spent 25 s of 143 s on it. Keys are digests of the
arrays' bytes (with their shapes and dtypes), so equal contents hit however the arrays
were made, and a changed point misses.
"""

from __future__ import annotations

import hashlib
import weakref
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import numpy as np

T = TypeVar("T")


def content_key(*parts: Any) -> bytes:
    """A digest of ``parts``: numpy arrays by shape, dtype and bytes, anything else by its
    ``repr`` (names, numbers, None)."""
    h = hashlib.blake2b(digest_size=20)
    for part in parts:
        if isinstance(part, np.ndarray):
            a = np.ascontiguousarray(part)
            h.update(f"array{a.shape}{a.dtype.str}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"\x00")
    return h.digest()


class ContentCache(Generic[T]):
    """``get(key, make)``: the value made for ``key`` before, else ``make()``, kept; the
    oldest unused entry goes when more than ``size`` are held. Values are shared between
    callers: cache only what they do not modify."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"cache size must be at least 1, got {size}")
        self.size = size
        self._entries: OrderedDict[bytes, T] = OrderedDict()
        self.hits = self.misses = 0
        _ALL.add(self)

    def get(self, key: bytes, make: Callable[[], T]) -> T:
        if key in self._entries:
            self._entries.move_to_end(key)
            self.hits += 1
            return self._entries[key]
        self.misses += 1
        value = make()
        self._entries[key] = value
        if len(self._entries) > self.size:
            self._entries.popitem(last=False)
        return value

    def clear(self) -> None:
        self._entries.clear()
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._entries)


_ALL: weakref.WeakSet[ContentCache] = weakref.WeakSet()


def clear_all() -> None:
    """Empty every cache, as a new process starts (a profile or a timing run after a
    warm-up run would otherwise find the warm-up's maps)."""
    for cache in list(_ALL):
        cache.clear()
