# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""An ordered map over spawned worker processes that never kills a busy worker.

``multiprocessing.Pool.terminate()`` kills workers wherever they are. A worker killed while it
sends a result holds the result queue's lock forever, and the pool's own clean-up then waits
for that lock: ``terminate()`` hangs (cpython#96995). It hung the suite here once, in
``generate_events``, which leaves a batch early by design. ``OrderedPool`` leaves instead by
cancelling what has not started and waiting for what has (at most one call per worker).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
import multiprocessing as mp
from typing import Any

__all__ = ['OrderedPool']


class OrderedPool:
    """``imap(fn, items)``: fn(item) for each item, in item order, in ``workers`` processes.

    With ``workers <= 1`` the calls run lazily in this process and ``initializer`` is not
    called (a caller that needs its effect here does it itself). Use it as a context manager:
    leaving the block (done, a ``break``, an error, Ctrl-C) cancels the calls not started and
    waits for the running ones.
    """

    def __init__(self, workers: int, *, initializer: Callable[..., None] | None = None,
                 initargs: tuple = ()) -> None:
        self.workers = int(workers)
        self._executor = (ProcessPoolExecutor(self.workers, mp_context=mp.get_context('spawn'),
                                              initializer=initializer, initargs=initargs)
                          if self.workers > 1 else None)

    @property
    def parallel(self) -> bool:
        return self._executor is not None

    def imap(self, fn: Callable[[Any], Any], items: Iterable) -> Iterator:
        """fn over items in order; in parallel every item is submitted at once."""
        if self._executor is None:
            return map(fn, items)
        return (f.result() for f in self.submit(fn, items))

    def submit(self, fn: Callable[[Any], Any], items: Iterable) -> list[Future]:
        """One future per item (parallel pools only)."""
        if self._executor is None:
            raise RuntimeError('submit: this pool runs in-process (workers <= 1); use imap')
        return [self._executor.submit(fn, item) for item in items]

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> OrderedPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
