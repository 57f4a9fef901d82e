# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Chains, re-slotting, RGB synthesis and rollout vs teacher forcing."""

import numpy as np
import pytest

from forest_model.evaluation.multistow import (
    build_chains,
    reslot,
    rollout_chains,
    run_multistow,
    synthesize_rgb,
)
from forest_model.evaluation.predictors import baseline_predictors

from .scenes import make_chain

R = 32


def _oracle(chain_by_id):
    """Returns the ground-truth post state, re-slotted like a perfect model would."""
    def predict(reqs):
        return [chain_by_id[s.stow_id].post_slots for _, _, s in reqs]
    return predict


def test_build_chains_follow_links_and_split_on_gaps():
    rng = np.random.default_rng(0)
    a = make_chain(rng, r=R, length=4, n0=1, bin_id='a')
    b = make_chain(rng, r=R, length=2, n0=0, bin_id='b')
    chains = build_chains(b + a[::-1])
    assert [[s.stow_id for s in c] for c in chains] == [[s.stow_id for s in a],
                                                         [s.stow_id for s in b]]
    split = build_chains(a[:1] + a[2:], min_length=2)  # a-1 rejected: a-2, a-3 remain
    assert [[s.stow_id for s in c] for c in split] == [['a-2', 'a-3']]


def test_reslot_recovers_the_permutation():
    rng = np.random.default_rng(1)
    prev, nxt = make_chain(rng, r=R, length=2, n0=3)
    perm = reslot(prev.post_slots, nxt.pre_slots)
    assert perm[0] == -1
    for k in range(1, nxt.n_slots):
        np.testing.assert_array_equal(prev.post_slots[perm[k]], nxt.pre_slots[k])


def test_perfect_predictions_roll_out_perfectly_and_cpg_is_stable():
    rng = np.random.default_rng(2)
    chains = [make_chain(rng, r=R, length=3, n0=1, bin_id=f'b{i}') for i in range(3)]
    by_id = {s.stow_id: s for c in chains for s in c}
    for mode in ('teacher', 'rollout', 'rollout_real_rgb'):
        scores = rollout_chains(chains, _oracle(by_id), mode)
        assert all(v == 1.0 for c in scores for v in c)
    cpg = baseline_predictors()['cp_gravity']
    tf = rollout_chains(chains, cpg, 'teacher')
    ro = rollout_chains(chains, cpg, 'rollout')
    # Step 1 of a rollout is the teacher-forced step itself.
    assert [c[0] for c in tf] == [c[0] for c in ro]
    result = run_multistow(chains, {'cp_gravity': cpg}, modes=('teacher', 'rollout'))
    assert result['chains'] == 3 and result['length_counts'] == {3: 3}
    assert [r['count'] for r in result['steps']] == [3, 3, 3]
    assert result['steps'][0]['cp_gravity']['teacher'] == pytest.approx(np.mean(
        [c[0] for c in tf]))


def test_synthesize_rgb_pastes_the_texture_into_the_mask():
    rng = np.random.default_rng(4)
    s = make_chain(rng, r=R, length=1, n0=1)[0]
    mask = s.post_slots[0]
    out = synthesize_rgb(s.pre_rgb, mask, s.induct_rgb)
    colour = s.induct_rgb[s.item][0]
    assert (out[mask] == colour).all(axis=1).mean() > 0.95
    np.testing.assert_array_equal(out[~mask], s.pre_rgb[~mask])
    np.testing.assert_array_equal(synthesize_rgb(s.pre_rgb, np.zeros_like(mask),
                                                 s.induct_rgb), s.pre_rgb)
