# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Branched stows (forest sim --branches): the alternatives of one pre-stow state, in the
simulator, in bags, in stage 1 and in the by-bin splits."""

from bag_edits import write_altered
import numpy as np
import pytest

from forest_model.bag import TOPICS, BagWriter, iter_events
from forest_model.errors import InvalidInputError
from forest_model.geometry.candidates import propose_candidates
from forest_model.sim import SimConfig, generate_events, simulate_bin
from forest_model.sim.generate import BRANCH_GRID
from forest_model.stage1.build import prepare_pre_state
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.canonical import item_mask_from_induct
from forest_model.stage1.dataset import build_dataset
from forest_model.train.data import split_holdout

SIM = SimConfig(height_px=64, branches=4)


def _groups(events):
    out = {}
    for e in events:
        out.setdefault(e.branch.group_id, []).append(e)
    return out


@pytest.fixture(scope='module')
def branched():
    return list(generate_events(40, 31, config=SIM, progress=False))


def test_branches_of_a_state_share_it_and_differ_in_the_intent(branched):
    groups = _groups(branched)
    assert len(groups) >= 8
    for gid, members in groups.items():
        assert [e.branch.index for e in members] == list(range(len(members)))
        assert all(e.branch.count == members[0].branch.count for e in members)
        first = members[0]
        assert first.stow_id == gid and first.branch.executed
        for e in members[1:]:
            assert e.stow_id == f'{gid}-b{e.branch.index}' and e.bin_id == first.bin_id
            # exact: the branches of a state carry the very images rendered once before it
            assert np.array_equal(e.pre_rgb, first.pre_rgb) and e.props == first.props
            assert np.array_equal(e.induct_rgb, first.induct_rgb)
            assert e.stamp_ns == first.stamp_ns + e.branch.index * 1_000_000
        if len(members) == 1:   # the item is not seen at induct as it fits: no alternatives
            continue
        # the counterfactuals are candidates the planner proposes for this state
        item = item_mask_from_induct(first.induct_rgb, induct_px_per_m=400.0,
                                     bin_width_m=first.bin_width_m,
                                     bin_height_m=first.bin_height_m, resolution=BRANCH_GRID)
        slots, _ = prepare_pre_state(first.pre_rgb, first.pre_labels, BRANCH_GRID)
        proposed = propose_candidates(slots, item)
        assert all(e.intent in proposed for e in members[1:])
        assert len({tuple(e.intent.as_vector()) for e in members}) == len(members)


def test_the_chain_goes_on_from_branch_zero():
    executed = max(([e for e in simulate_bin(31, b, SIM) if e.branch.executed]
                    for b in range(6)), key=len)
    assert len(executed) >= 3
    for prev, nxt in zip(executed, executed[1:]):
        # the next pre-stow state is branch 0's post-stow state (label numbers aside)
        # exact: two renders of one world state, no physics step between them
        assert np.array_equal(prev.post_labels > 0, nxt.pre_labels > 0)
    assert [e.extras['chain_step'] for e in executed] == list(range(len(executed)))


def test_branched_generation_is_deterministic_and_counts_every_branch():
    a = list(generate_events(12, 32, config=SIM, progress=False))
    b = list(generate_events(12, 32, config=SIM, progress=False, workers=2))
    assert len(a) == 12
    for x, y in zip(a, b):
        assert x.stow_id == y.stow_id and x.branch == y.branch
        # exact: one bin's simulation, the same seeds, whichever process runs it
        assert np.array_equal(x.post_labels, y.post_labels)


def test_repeats_are_independent_outcomes_of_the_same_intent(branched):
    # the repeat executes the same intent with other noise: it agrees on success mostly,
    # not always on the LO after
    agree = np.mean([e.branch.repeat_success == e.success for e in branched])
    differ = np.mean([abs(e.branch.repeat_lo_after_m - e.lo_after_m) > 1e-4
                      for e in branched if e.success])
    assert agree > 0.7 and differ > 0.1


def test_branches_out_of_range_are_refused():
    with pytest.raises(InvalidInputError, match='branches'):
        SimConfig(branches=0)


def test_branches_survive_the_bag_and_old_readers_ignore_nothing(branched, tmp_path):
    with BagWriter(tmp_path / 'b') as w:
        for e in branched:
            w.write_event(e)
    back = list(iter_events(tmp_path / 'b'))
    assert [e.stow_id for e in back] == [e.stow_id for e in branched]
    assert all(x.branch == y.branch for x, y in zip(branched, back))


def test_a_contradictory_branch_message_costs_only_its_event(branched, tmp_path):
    def alter(i, topic, msg):
        if topic == TOPICS['branch'].name and i == 1:
            msg.branch = 9          # beyond its count
        if topic == TOPICS['branch'].name and i == 2:
            msg.group_id = ''

    bag = write_altered(tmp_path / 'odd', branched[:8], alter)
    skipped = []
    back = list(iter_events(bag, skipped=skipped))
    assert [e.stow_id for e in back] == [e.stow_id for i, e in enumerate(branched[:8])
                                         if i not in (1, 2)]
    assert len(skipped) == 2 and all('/stow/branch' in str(s) for s in skipped)


def test_stage1_chains_skip_counterfactuals_and_splits_keep_groups(branched, tmp_path):
    with BagWriter(tmp_path / 'b') as w:
        for e in branched:
            w.write_event(e)
    build_dataset([tmp_path / 'b'], tmp_path / 'cache', progress=False)
    cache = SampleCache(tmp_path / 'cache')
    by_id = {e.stow_id: e for e in branched}
    samples = list(cache)
    assert len(samples) >= 20
    for s in samples:
        ev = by_id[s.stow_id]
        if not ev.branch.executed:
            assert s.chain_prev == '' and s.chain_step == 0
        elif s.chain_prev:
            assert by_id[s.chain_prev].branch.executed
            assert s.chain_step == ev.extras['chain_step']
    train, held = split_holdout(samples, 8, seed=0, max_fraction=0.5)
    assert held
    group_of = {s.stow_id: by_id[s.stow_id].branch.group_id for s in samples}
    assert {group_of[s.stow_id] for s in train}.isdisjoint(
        {group_of[s.stow_id] for s in held})
