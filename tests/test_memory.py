"""Every cache has a bound (the RSS figure itself is measured by ``gfm-env bench --memory``)."""

import numpy as np

from gfm_env import evaluate, system
from gfm_env.scenarios import DisturbanceSampler
from gfm_env.simulator import simulate


def test_lru_cache_keeps_the_most_recent_entries():
    cache = system.LRUCache(2)
    cache.put("a", 1)
    cache.put("b", 2)
    assert cache.get("a") == 1  # "a" is now the most recent
    cache.put("c", 3)
    assert len(cache) == 2 and "b" not in cache and cache.get("a") == 1 and cache.get("c") == 3


def test_system_caches_stay_within_their_bounds(monkeypatch):
    monkeypatch.setattr(system, "YRED_CACHE_SIZE", 6)
    monkeypatch.setattr(system, "VALIDATED_CACHE_SIZE", 5)
    sys_ = system.System("S1")
    rng = np.random.default_rng(0)
    events = [DisturbanceSampler().sample(rng, "S1") for _ in range(24)]
    for k in range(0, 24, 4):
        simulate(sys_, events[k:k + 4], 0.011, t_end=1.0)
        assert len(sys_._yred_cache) <= 6 and len(sys_._validated) <= 5
    assert len(sys_._yred_cache) == 6 and len(sys_._validated) == 5  # full: the bound, not luck, holds them


def test_module_caches_are_bounded():
    assert system._SYSTEMS.maxsize == system.SYSTEM_CACHE_SIZE
    assert evaluate._REFERENCES.maxsize == evaluate.REFERENCE_CACHE_SIZE
