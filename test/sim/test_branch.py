# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""branch_outcomes replays a stow from one pre-state; the spread of its outcomes is scored."""

import numpy as np
import pytest

from forest_model.evaluation.spread import outcome_spread, spread_table, stow_spread
from forest_model.sim import SimConfig, branch_outcomes, simulate_bin
from forest_model.stage1.build import build_sample
from forest_model.stage1.sample import Sample

SIM = SimConfig(height_px=64)


def test_branches_share_the_pre_state_and_differ_only_in_the_outcome():
    differ = 0
    for bin_index in range(4):
        chain = simulate_bin(11, bin_index, SIM)
        for step in range(len(chain)):
            outcomes = branch_outcomes(11, bin_index, step, 3, SIM)
            assert len(outcomes) == 3
            for ev in outcomes:
                # the same stow as the chain's own: replayed up to the pre-stow state
                assert np.array_equal(ev.pre_rgb, chain[step].pre_rgb)
                assert np.array_equal(ev.pre_labels, chain[step].pre_labels)
                assert ev.intent == chain[step].intent and ev.props == chain[step].props
            placed = [ev.post_labels == ev.ground_truth.new_item_post_label for ev in outcomes]
            differ += not all(np.array_equal(placed[0], p) for p in placed[1:])
        assert branch_outcomes(11, bin_index, len(chain), 2, SIM) == []
    assert differ >= 3, 'execution noise should move the new item in several stows'


def test_branches_are_deterministic():
    a, b = (branch_outcomes(12, 0, 0, 2, SIM) for _ in range(2))
    assert all(np.array_equal(x.post_labels, y.post_labels) for x, y in zip(a, b))


def test_identical_outcomes_score_one_and_medoid_bounds_pairwise():
    ev = branch_outcomes(13, 1, 0, 1, SIM)[0]
    sample = build_sample(ev)
    assert isinstance(sample, Sample)
    same = stow_spread([sample, sample, sample])
    assert same.scores['pairwise_n_iou'] == pytest.approx(1.0)
    assert same.scores['medoid_n_iou'] == pytest.approx(1.0)
    spreads = outcome_spread(13, 6, n=3, sim=SIM, progress=False)
    assert spreads
    for s in spreads:
        for metric in ('n_iou', 'o_iou'):
            pair, med = s.scores[f'pairwise_{metric}'], s.scores[f'medoid_{metric}']
            assert np.isnan(pair) or 0.0 <= pair <= med + 1e-9 <= 1.0 + 1e-9
    table = spread_table(spreads)
    assert sum(row['stows'] for row in table.values()) == len(spreads)
    with pytest.raises(ValueError, match='n: expected >= 2'):
        outcome_spread(13, 1, n=1, sim=SIM)
