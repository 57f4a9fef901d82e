# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""mirror_sample: the left-right mirror of a stow, used by forest train --mirror."""

import numpy as np

from forest_model.evaluation.baselines import copy_paste_gravity
from forest_model.evaluation.metrics import iou
from forest_model.sim import SimConfig, simulate_bin
from forest_model.stage1.build import build_sample
from forest_model.stage1.sample import Sample
from forest_model.train.data import mirror_sample


def _samples(n=12):
    out = []
    for b in range(8):
        for ev in simulate_bin(21, b, SimConfig(height_px=64)):
            s = build_sample(ev)
            if isinstance(s, Sample) and s.success:
                out.append(s)
    return out[:n]


def test_mirror_flips_every_spatial_field_and_twice_is_identity():
    samples = _samples()
    assert {s.mode for s in samples} == {0, 1}
    for s in samples:
        m = mirror_sample(s)
        assert np.array_equal(m.post_slots, s.post_slots[:, :, ::-1])
        assert np.array_equal(m.pre_rgb, s.pre_rgb[:, ::-1])
        assert np.array_equal(m.item, s.item[:, ::-1])
        place = s.intent[1:5]
        assert np.allclose(m.intent[1:5], [1 - place[2], place[1], 1 - place[0], place[3]])
        assert m.intent[3] >= m.intent[1] and m.intent[0] == s.intent[0]
        if s.mode == 0:
            assert np.all(m.intent[5:] == 0)          # no sweep box stays no sweep box
        else:
            assert m.intent[7] >= m.intent[5]
        back = mirror_sample(m)
        for field in ('pre_slots', 'post_slots', 'pre_rgb', 'item', 'induct_rgb'):
            assert np.array_equal(getattr(back, field), getattr(s, field)), field
        assert np.allclose(back.intent, s.intent)


def test_mirrored_intent_places_the_item_where_the_mirrored_masks_are():
    """Copy-paste + gravity of the mirror is (nearly) the mirror of copy-paste + gravity."""
    for s in _samples():
        cp = copy_paste_gravity(s.pre_slots, s.item, s.intent)[0]
        m = mirror_sample(s)
        cp_m = copy_paste_gravity(m.pre_slots, m.item, m.intent)[0]
        assert iou(cp_m, cp[:, ::-1]) > 0.8, s.stow_id
