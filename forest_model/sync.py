# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Grouping the separately published parts of one stow event (images, masks, context)."""

from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass
import threading

import numpy as np

__all__ = ['Dropped', 'EventSynchronizer', 'LatencyStats']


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

    def __init__(self, required, *, timeout_s: float, max_pending: int):
        self.required = tuple(required)
        self.timeout_s = float(timeout_s)
        self.max_pending = int(max_pending)
        self._pending: OrderedDict[int, tuple[float, dict]] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, key: int, name: str, value, now: float) -> tuple[dict | None, list[Dropped]]:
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


class LatencyStats:
    """A bounded window of latencies (ms) with percentiles; thread-safe."""

    def __init__(self, window: int = 1000):
        self._values: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()

    def add(self, latency_ms: float) -> None:
        with self._lock:
            self._values.append(float(latency_ms))

    def percentiles(self, qs=(50, 90, 99)) -> dict[int, float]:
        """Return {q: value}; NaN when empty."""
        with self._lock:
            values = np.array(self._values, dtype=np.float64)
        if values.size == 0:
            return {q: float('nan') for q in qs}
        return {q: float(np.percentile(values, q)) for q in qs}

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)
