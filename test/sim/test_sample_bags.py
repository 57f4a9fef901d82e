# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The simulator still reproduces the committed sample bags bit for bit (first events)."""

from itertools import islice
from pathlib import Path

import numpy as np
import pytest

from forest_model.bag import iter_events
from forest_model.sim import SimConfig, generate_events

BAGS = Path(__file__).resolve().parents[2] / 'bags'
ARRAYS = ('pre_rgb', 'post_rgb', 'induct_rgb', 'pre_labels', 'post_labels')


@pytest.mark.parametrize('name, seed, n, chain, family', [
    ('sample_test', 8300, 12, (1, 5), 'base'), ('sample_chains', 3000, 8, (2, 5), 'base'),
    ('sample_unseen', 9300, 8, (1, 5), 'unseen')])
def test_regenerated_events_match_committed_bag(name, seed, n, chain, family):
    config = SimConfig(height_px=64, chain_min=chain[0], chain_max=chain[1], family=family)
    stored = list(islice(iter_events(BAGS / name), n))
    fresh = list(generate_events(n, seed, config=config, progress=False))
    assert len(stored) == len(fresh) == n
    for a, b in zip(stored, fresh):
        assert (a.stow_id, a.stamp_ns, a.success) == (b.stow_id, b.stamp_ns, b.success)
        assert a.intent.as_vector().tolist() == b.intent.as_vector().tolist()
        assert (a.lo_before_m, a.lo_after_m) == (b.lo_before_m, b.lo_after_m)
        for f in ARRAYS:
            assert np.array_equal(getattr(a, f), getattr(b, f)), (a.stow_id, f)
        assert np.array_equal(a.ground_truth.post_label_of_pre,
                              b.ground_truth.post_label_of_pre)
        assert a.ground_truth.new_item_post_label == b.ground_truth.new_item_post_label
