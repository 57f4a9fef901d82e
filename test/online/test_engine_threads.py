# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ForesightEngine's torch thread policy: auto picks one thread for a single candidate."""

import pytest
import torch

from forest_model.bag import iter_events
from forest_model.errors import InvalidInputError
from forest_model.online.engine import AUTO_ONE_THREAD_UP_TO, ForesightEngine, StowQuery


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_thread_policy_and_restore(world_checkpoint, sample_test_bag, two_threads):
    auto = ForesightEngine.load(world_checkpoint)
    assert auto.threads_for(1) == 1
    assert auto.threads_for(AUTO_ONE_THREAD_UP_TO + 1) == 2
    assert ForesightEngine.load(world_checkpoint, threads=3).threads_for(1) == 3
    with pytest.raises(InvalidInputError, match='threads'):
        ForesightEngine(auto.model, threads=-1)
    ev = next(iter_events(sample_test_bag))
    query = StowQuery(stow_id=ev.stow_id, pre_rgb=ev.pre_rgb, pre_labels=ev.pre_labels,
                      induct_rgb=ev.induct_rgb, props=ev.props, bin_width_m=ev.bin_width_m,
                      bin_height_m=ev.bin_height_m)
    one, two = (auto.predict(query, [ev.intent] * k, steps=2, seed=0) for k in (1, 2))
    assert torch.get_num_threads() == 2            # restored after each request
    # the thread count changes the arithmetic order only: same prediction
    assert (one[0].label_image == two[0].label_image).mean() > 0.99
