"""The content cache keys arrays by what they hold, not by which object they are."""

from __future__ import annotations

import numpy as np
import pytest

from rearrange_common.content_cache import ContentCache, content_key


def test_equal_contents_share_a_key_and_any_change_makes_another():
    a = np.arange(12, dtype=float).reshape(4, 3)
    assert content_key(a, "x", 0.5) == content_key(a.copy(), "x", 0.5)
    assert content_key(np.asfortranarray(a)) == content_key(a)
    moved = a.copy()
    moved[2, 1] += 1e-9
    keys = {content_key(a), content_key(moved), content_key(a.reshape(3, 4)),
            content_key(a.astype(np.float32)), content_key(a, "y"), content_key(a, None)}
    assert len(keys) == 6


def test_the_cache_makes_a_value_once_and_drops_the_least_recently_used():
    cache: ContentCache[str] = ContentCache(2)
    made = []

    def make(name):
        return lambda: made.append(name) or name

    assert cache.get(b"a", make("a")) == "a"
    assert cache.get(b"a", make("again")) == "a"  # kept: not made again
    cache.get(b"b", make("b"))
    cache.get(b"a", make("a2"))  # a is now the more recent
    cache.get(b"c", make("c"))  # b goes
    assert len(cache) == 2 and made == ["a", "b", "c"]
    assert cache.get(b"b", make("b2")) == "b2"
    assert (cache.hits, cache.misses) == (2, 4)
    with pytest.raises(ValueError, match="at least 1"):
        ContentCache(0)


def test_clear_all_empties_every_cache():
    from rearrange_common.content_cache import clear_all

    a, b = ContentCache(2), ContentCache(2)
    a.get(b"x", lambda: 1)
    b.get(b"y", lambda: 2)
    clear_all()
    assert len(a) == len(b) == 0
