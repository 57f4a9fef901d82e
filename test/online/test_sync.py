# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The event synchronizer joins parts by stamp, stays bounded and times out."""

import math
import threading
import time

from forest_model.online.sync import Backlog, EventSynchronizer, LatencyStats, PriorityGate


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


def test_backlog_drops_oldest_and_wakes_its_worker():
    backlog = Backlog(max_len=2)
    assert backlog.put(1) == [] and backlog.put(2) == []
    assert backlog.put(3) == [1] and len(backlog) == 2
    assert backlog.get() == 2 and backlog.get() == 3
    assert backlog.get(timeout=0.01) is None
    got = []
    worker = threading.Thread(target=lambda: got.append(backlog.get()))
    worker.start()
    backlog.put('job')
    worker.join(timeout=10)
    assert got == ['job']
    waiting = threading.Thread(target=lambda: got.append(backlog.get()))
    waiting.start()
    backlog.close()
    waiting.join(timeout=10)
    assert got == ['job', None]


def test_priority_gate_serves_urgent_holders_first():
    gate = PriorityGate()
    order = []
    release = threading.Event()
    started = threading.Event()

    def routine(name, hold=None):
        with gate.hold(urgent=False):
            started.set()
            order.append(name)
            if hold is not None:
                hold.wait(10)

    def urgent():
        with gate.hold(urgent=True):
            order.append('urgent')

    first = threading.Thread(target=routine, args=('first', release))
    first.start()
    assert started.wait(10)
    late_urgent = threading.Thread(target=urgent)
    late_urgent.start()
    deadline = time.monotonic() + 10
    while gate.urgent_waiting == 0 and time.monotonic() < deadline:
        time.sleep(0.001)   # polling a condition with a deadline: the urgent holder queues
    second = threading.Thread(target=routine, args=('second',))
    second.start()
    release.set()
    for t in (first, late_urgent, second):
        t.join(timeout=10)
    assert order == ['first', 'urgent', 'second']
