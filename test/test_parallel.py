# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""OrderedPool: order kept, errors raised, leaving early returns (no worker is killed)."""

import math

import pytest

from forest_model.parallel import OrderedPool


@pytest.mark.parametrize('workers', [1, 2])
def test_results_come_in_item_order(workers):
    with OrderedPool(workers) as pool:
        assert list(pool.imap(math.factorial, range(12))) == [math.factorial(i)
                                                              for i in range(12)]


def test_a_worker_error_reaches_the_caller_and_the_pool_closes():
    with pytest.raises(ValueError, match='negative'), OrderedPool(2) as pool:
        list(pool.imap(math.factorial, [3, 4, -1, 5]))


def test_leaving_early_cancels_the_rest_and_returns():
    # The pattern that hung multiprocessing.Pool.terminate(): leave while workers are busy.
    for _ in range(3):
        with OrderedPool(2) as pool:
            for value in pool.imap(math.factorial, [2000] * 40):
                assert value > 0
                break
        with pytest.raises(RuntimeError, match='shutdown'):  # closed, not left running
            pool.submit(math.factorial, [1])


def test_in_process_pools_have_no_futures():
    with OrderedPool(1) as pool, pytest.raises(RuntimeError, match='in-process'):
        pool.submit(math.factorial, [1])
