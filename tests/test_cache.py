"""The process's in-memory caches: one bounded least-recently-used helper, one reset."""

from __future__ import annotations

import pytest

from slungload.core.cache import BoundedCache, caches, clear_caches


def test_the_least_recently_used_entry_goes_first():
    c = BoundedCache("test: lru", 2)
    c.put("a", 1)
    c.put("b", 2)
    assert c.get("a") == 1  # "a" now the most recent
    c.put("c", 3)
    assert "b" not in c and c.get("a") == 1 and c.get("c") == 3 and len(c) == 2
    made = []
    assert c.get_or_make("d", lambda: made.append(1) or 4) == 4
    assert c.get_or_make("d", lambda: made.append(1) or 5) == 4 and made == [1]
    with pytest.raises(ValueError, match="maxsize"):
        BoundedCache("test: empty", 0)


def test_clear_caches_empties_every_cache_of_the_process():
    import slungload
    from slungload.sim import (  # noqa: F401
        engine,  # noqa: F401 - its builds' cache
        loop_modes,
        mpc_prediction,
        onboard_model,
    )

    names = {c.name for c in caches()}
    assert {"flight-software builds", "on-board linearisations",
            "swing-MPC prediction models", "closed-loop swing modes"} <= names
    c = BoundedCache("test: cleared", 4)
    c.put(1, 1)
    slungload.clear_caches()
    assert len(c) == 0 and all(len(x) == 0 for x in caches())
    clear_caches()
