# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The engine's copy-paste + gravity answer (the fallback) and its induct camera scale."""

import numpy as np
import pytest

from forest_model.errors import InvalidInputError
from forest_model.geometry import copy_paste_gravity
from forest_model.online.engine import ForesightEngine
from forest_model.types import StowMode

from .conftest import stow_query


def test_baseline_answers_like_forest_with_cpg_masks(world_checkpoint, events):
    engine = ForesightEngine.load(world_checkpoint)
    for mode in StowMode:
        query, intent = stow_query(events[mode]), events[mode].intent
        forest = engine.predict(query, [intent], steps=1, samples=1)[0]
        base = engine.predict_baseline(query, [intent, intent])
        assert len(base) == 2
        b = base[0]
        expected = copy_paste_gravity(b.pre_slots_model, b.item_model, intent.as_vector())
        assert np.array_equal(b.slots_model, expected)
        assert np.array_equal(b.pre_slots_model, forest.pre_slots_model)
        assert b.slot_masks.shape == forest.slot_masks.shape
        assert b.label_image.shape == forest.label_image.shape == query.pre_labels.shape
        prob = b.new_item_probability   # the 0/1 mask, linearly resized
        assert prob.min() >= 0.0 and prob.max() <= 1.0 and (prob[b.slot_masks[0]] >= 0.5).all()
        assert np.isfinite(b.dlo_m) and np.isfinite(b.dlo_geometric_m)
        assert (b.confidence, b.steps, b.samples) == (0.0, 0, 0)
        assert b.slot_masks[0].any()   # the new item is in the image


def test_induct_scale_decides_the_item_size(world_checkpoint, events):
    query = stow_query(events[StowMode.DIRECT_INSERT])
    default = ForesightEngine.load(world_checkpoint)
    assert default.stage1.induct_px_per_m is None
    item = default.prepare(query).item
    finer = ForesightEngine.load(world_checkpoint, induct_px_per_m=800.0)
    assert finer.stage1.induct_px_per_m == 800.0
    assert 0 < finer.prepare(query).item.sum() < item.sum()   # the same pixels: a smaller item
    coarse = ForesightEngine.load(world_checkpoint, induct_px_per_m=20.0)
    with pytest.raises(InvalidInputError, match='larger than the bin'):
        coarse.prepare(query)
