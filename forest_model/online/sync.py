# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Grouping the separately published parts of one stow event (images, masks, context)."""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
import threading
from typing import Any

import numpy as np

__all__ = ['Backlog', 'Counts', 'Dropped', 'EventSynchronizer', 'LatencyStats', 'PriorityGate']


@dataclass(frozen=True)
class Dropped:
    """An incomplete set that was dropped, and why."""

    key: int
    present: tuple[str, ...]
    missing: tuple[str, ...]
    reason: str


class EventSynchronizer:
    """Collects the parts of one event by key (the shared header stamp); thread-safe.

    A set is returned by :meth:`add` as soon as every required part has arrived. Sets still
    incomplete after ``timeout_s`` are dropped by :meth:`expire`; when more than
    ``max_pending`` sets are open, the oldest is dropped. A part that arrives twice replaces the
    earlier one.
    """

    def __init__(self, required: Iterable[str], *, timeout_s: float, max_pending: int):
        self.required = tuple(required)
        self.timeout_s = float(timeout_s)
        self.max_pending = int(max_pending)
        self._pending: OrderedDict[int, tuple[float, dict]] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, key: int, name: str, value: Any, now: float
            ) -> tuple[dict | None, list[Dropped]]:
        """Add one part; return (the complete set or None, sets dropped to stay bounded)."""
        if name not in self.required:
            raise KeyError(f'unknown part {name!r}; expected one of {self.required}')
        dropped = []
        with self._lock:
            if key not in self._pending:
                self._pending[key] = (now, {})
            self._pending[key][1][name] = value
            parts = self._pending[key][1]
            if all(n in parts for n in self.required):
                del self._pending[key]
                return parts, dropped
            while len(self._pending) > self.max_pending:
                old_key, (_, old_parts) = self._pending.popitem(last=False)
                dropped.append(self._dropped(old_key, old_parts, 'too many incomplete sets'))
        return None, dropped

    def expire(self, now: float) -> list[Dropped]:
        """Drop and return the sets older than the timeout."""
        dropped = []
        with self._lock:
            for key in [k for k, (t, _) in self._pending.items() if now - t > self.timeout_s]:
                _, parts = self._pending.pop(key)
                dropped.append(self._dropped(key, parts, f'incomplete after {self.timeout_s} s'))
        return dropped

    def get(self, key: int) -> dict | None:
        """A copy of the parts filed under key so far, or None."""
        with self._lock:
            entry = self._pending.get(key)
            return None if entry is None else dict(entry[1])

    def discard(self, key: int) -> dict | None:
        """Forget the set filed under key; return its parts (None when there was none)."""
        with self._lock:
            entry = self._pending.pop(key, None)
            return None if entry is None else entry[1]

    def __len__(self) -> int:
        with self._lock:
            return len(self._pending)

    def __contains__(self, key: int) -> bool:
        with self._lock:
            return key in self._pending

    def _dropped(self, key, parts, reason) -> Dropped:
        present = tuple(n for n in self.required if n in parts)
        missing = tuple(n for n in self.required if n not in parts)
        return Dropped(key, present, missing, reason)


class Counts:
    """Named event counters of a node; thread-safe."""

    def __init__(self, names: Iterable[str]):
        self._values = dict.fromkeys(names, 0)
        self._lock = threading.Lock()

    def add(self, *names: str) -> None:
        with self._lock:
            for name in names:
                self._values[name] += 1

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._values[name]

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._values)


class LatencyStats:
    """A bounded window of latencies (ms) with percentiles; thread-safe."""

    def __init__(self, window: int = 1000):
        self._values: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()

    def add(self, latency_ms: float) -> None:
        with self._lock:
            self._values.append(float(latency_ms))

    def percentiles(self, qs: Sequence[int] = (50, 90, 99)) -> dict[int, float]:
        """Return {q: value}; NaN when empty."""
        with self._lock:
            values = np.array(self._values, dtype=np.float64)
        if values.size == 0:
            return {q: float('nan') for q in qs}
        return {q: float(np.percentile(values, q)) for q in qs}

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)


class Backlog:
    """A bounded FIFO of jobs for one worker thread, woken by a condition; thread-safe.

    :meth:`put` drops (and returns) the oldest job when ``max_len`` jobs wait already;
    :meth:`get` blocks until a job arrives or :meth:`close` is called (then it returns None).
    """

    def __init__(self, max_len: int):
        self.max_len = int(max_len)
        self._jobs: deque = deque()
        self._cond = threading.Condition()
        self._closed = False

    def put(self, job: Any) -> list:
        """Queue a job; return the jobs dropped to stay within max_len (oldest first)."""
        with self._cond:
            self._jobs.append(job)
            dropped = []
            while len(self._jobs) > self.max_len:
                dropped.append(self._jobs.popleft())
            self._cond.notify()
            return dropped

    def get(self, timeout: float | None = None) -> Any:
        """The oldest job; None after close() or when timeout passes with nothing queued."""
        with self._cond:
            self._cond.wait_for(lambda: self._jobs or self._closed, timeout)
            if self._closed or not self._jobs:
                return None
            return self._jobs.popleft()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._jobs)


class PriorityGate:
    """One holder at a time; urgent holders (service calls) go before routine ones (topics).

    A routine holder waits while any urgent one waits, so an urgent caller waits at most for
    the one routine job in progress. Thread-safe.
    """

    def __init__(self):
        self._cond = threading.Condition()
        self._busy = False
        self._urgent = 0

    @contextmanager
    def hold(self, *, urgent: bool) -> Iterator[None]:
        with self._cond:
            self._urgent += urgent
            try:
                self._cond.wait_for(lambda: not self._busy and (urgent or not self._urgent))
            finally:
                self._urgent -= urgent
            self._busy = True
        try:
            yield
        finally:
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    @property
    def urgent_waiting(self) -> int:
        with self._cond:
            return self._urgent
