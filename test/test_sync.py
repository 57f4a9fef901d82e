# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The event synchronizer joins parts by stamp, stays bounded and times out."""

import math

from forest_model.sync import EventSynchronizer, LatencyStats


def test_complete_set_is_returned_once_all_parts_arrived():
    sync = EventSynchronizer(('a', 'b', 'c'), timeout_s=1.0, max_pending=4)
    assert sync.add(7, 'a', 1, now=0.0) == (None, [])
    assert sync.add(8, 'a', 10, now=0.0)[0] is None
    assert sync.add(7, 'b', 2, now=0.1)[0] is None
    assert sync.add(7, 'b', 3, now=0.2)[0] is None     # a repeat replaces the earlier part
    complete, dropped = sync.add(7, 'c', 4, now=0.3)
    assert complete == {'a': 1, 'b': 3, 'c': 4} and dropped == []
    assert 7 not in sync and 8 in sync and len(sync) == 1


def test_timeout_and_bound_drop_incomplete_sets_with_reasons():
    sync = EventSynchronizer(('a', 'b'), timeout_s=1.0, max_pending=2)
    sync.add(1, 'a', 0, now=0.0)
    sync.add(2, 'b', 0, now=0.5)
    _, dropped = sync.add(3, 'a', 0, now=0.6)
    assert [d.key for d in dropped] == [1] and dropped[0].missing == ('b',)
    assert 'too many' in dropped[0].reason
    expired = sync.expire(now=1.55)
    assert [d.key for d in expired] == [2] and expired[0].present == ('b',)
    assert 'incomplete after 1.0 s' in expired[0].reason
    assert len(sync) == 1


def test_latency_percentiles():
    stats = LatencyStats(window=100)
    assert all(math.isnan(v) for v in stats.percentiles().values())
    for v in range(1, 201):
        stats.add(v)
    assert len(stats) == 100   # window keeps the last 100: 101..200
    assert stats.percentiles((50,))[50] == 150.5
