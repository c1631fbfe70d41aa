"""twin/model/identity_cache.py keeps a value per combination of the very objects, the last few."""

from __future__ import annotations

from twin.model.identity_cache import IdentityCache


class _Thing:
    pass


def test_a_value_is_made_once_per_objects_and_the_oldest_are_dropped() -> None:
    """The same objects get the same value without a second make; equal but distinct objects
    get their own; beyond ``kept`` the oldest go."""
    made = []
    cache: IdentityCache[tuple[int, int]] = IdentityCache(kept=2)

    def make(a: _Thing, b: _Thing) -> tuple[int, int]:
        made.append((a, b))
        return id(a), id(b)

    x, y, z = _Thing(), _Thing(), _Thing()
    assert cache.get(make, x, y) is cache.get(make, x, y)
    assert len(made) == 1
    cache.get(make, y, x)
    cache.get(make, x, z)
    assert len(made) == 3 and len(cache) == 2
    cache.get(make, x, y)  # dropped as the oldest: made again
    assert len(made) == 4
