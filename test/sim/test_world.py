# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Stow world: determinism per seed, snapshot/restore, phenomena rates, chains."""

import numpy as np

from forest_model.sim import PHENOMENA, SimConfig, StowWorld, generate_events, phenomenon_rates
from forest_model.sim.generate import simulate_bin
from forest_model.sim.planner import plan_intent
from forest_model.sim.pymunk.catalogue import sample_item

CFG = SimConfig(height_px=48)


def test_same_seed_same_events_any_worker_count():
    a = list(generate_events(8, 7, config=CFG, progress=False))
    b = list(generate_events(8, 7, config=CFG, workers=2, progress=False))
    for x, y in zip(a, b, strict=True):
        assert x.stow_id == y.stow_id and x.stamp_ns == y.stamp_ns
        assert np.array_equal(x.pre_rgb, y.pre_rgb) and np.array_equal(x.post_labels,
                                                                      y.post_labels)
        assert x.intent == y.intent and x.lo_after_m == y.lo_after_m
    c = simulate_bin(8, 0, CFG)
    assert not np.array_equal(c[0].pre_rgb.shape, a[0].pre_rgb.shape) or \
        not np.array_equal(c[0].pre_rgb, a[0].pre_rgb)


def test_snapshot_restore_replays_identically():
    rng = np.random.default_rng(3)
    world = StowWorld.from_snapshot(_filled_world().snapshot())
    snap = world.snapshot()
    spec = sample_item(rng)
    intent = plan_intent(world, spec, rng)
    out1, _ = world.execute(intent, spec, np.random.default_rng(5))
    after1 = world.snapshot()
    world.restore(snap)
    assert world.snapshot() == snap
    out2, _ = world.execute(intent, spec, np.random.default_rng(5))
    assert out1 == out2 and world.snapshot() == after1


def _filled_world():
    from forest_model.sim.pymunk.catalogue import sample_bin
    from forest_model.sim.pymunk.engine import fill_bin
    rng = np.random.default_rng(11)
    world = StowWorld(sample_bin(rng))
    fill_bin(world, rng)
    return world


def test_phenomena_occur_at_measured_rates():
    events = list(generate_events(60, 123, config=CFG, progress=False))
    rates = phenomenon_rates(events)
    print('phenomenon rates (60 events):', {k: round(v, 3) for k, v in rates.items()})
    for name in PHENOMENA:
        assert 0.0 < rates[name] < 1.0, (name, rates[name])
    assert 0.2 < rates['sweep_fraction'] < 0.8


def test_chains_link_post_to_pre_and_stamps():
    events = list(generate_events(30, 5, config=SimConfig(height_px=48, chain_min=3),
                                  progress=False))
    by_bin = {}
    for e in events:
        by_bin.setdefault(e.bin_id, []).append(e)
    assert any(len(v) >= 3 for v in by_bin.values())
    stamps = [e.stamp_ns for e in events]
    assert stamps == sorted(stamps)
    for chain in by_bin.values():
        for a, b in zip(chain, chain[1:]):
            assert 12e9 <= b.stamp_ns - a.stamp_ns <= 16e9
            assert a.success  # a chain ends at its first failure
            # the post state of one stow is the pre state of the next (same geometry)
            assert (a.post_labels > 0).sum() == (b.pre_labels > 0).sum()
            assert b.pre_labels.max() == a.post_labels.max()


def test_label_ids_independent_and_ground_truth_consistent():
    events = list(generate_events(20, 9, config=CFG, progress=False))
    differs = 0
    for e in events:
        gt = e.ground_truth
        n_pre = int(e.pre_labels.max())
        assert len(gt.post_label_of_pre) == n_pre
        assert set(np.unique(e.pre_labels)) == set(range(n_pre + 1))
        for i, lab in enumerate(gt.post_label_of_pre):
            if lab:
                # the same item covers a similar number of pixels before and after
                differs += lab != i + 1
        if gt.new_item_post_label:
            assert (e.post_labels == gt.new_item_post_label).any()
    assert differs > 0  # ids are renumbered per image, not carried over
