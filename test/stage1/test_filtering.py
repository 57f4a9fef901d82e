# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Every rejection reason on a crafted bad event; the missing-mask error."""

import numpy as np
import pytest

from forest_model.errors import InvalidInputError
from forest_model.stage1 import (
    Rejection,
    RejectReason,
    Sample,
    Stage1Config,
    build_sample,
    match_post_to_pre,
)
from forest_model.stage1.filtering import MAX_INSTANCES, RejectionCounter, coerce_intent

from .stage1_scenes import BLUE, GREEN, POST, PRE, RED, make_event

CONFIG = Stage1Config(resolution=32, induct_px_per_m=400.0)


def reason(event):
    out = build_sample(event, CONFIG)
    assert isinstance(out, Rejection), out
    assert out.stow_id == event.stow_id and out.detail
    return out.reason


def test_good_event_is_kept():
    sample = build_sample(make_event(PRE, POST), CONFIG)
    assert isinstance(sample, Sample)
    assert sample.pre_slots.shape == sample.post_slots.shape == (3, 32, 32)
    assert sample.item.any() and sample.induct_rgb.shape == (32, 32, 3)
    assert sample.intent.shape == (9,) and sample.props.shape == (6,)


def test_count_mismatch():
    assert reason(make_event(PRE, POST[:2])) is RejectReason.COUNT_MISMATCH
    assert reason(make_event(PRE, POST + [(150, 5, 20, 20, RED)])) is \
        RejectReason.COUNT_MISMATCH


def test_empty_masks():
    event = make_event(PRE, POST)
    event.post_labels = np.zeros_like(event.post_labels)
    assert reason(event) is RejectReason.EMPTY_MASK
    event = make_event(PRE, POST)
    event.pre_labels = event.pre_labels.copy()
    event.pre_labels[0, 0] = 7  # a one-pixel instance
    assert reason(event) is RejectReason.EMPTY_MASK


def test_a_label_map_of_too_many_instances_costs_only_its_event():
    """A depth image or noise on a mask topic is rejected on its count of label ids, before
    stage 1 builds one full-resolution mask per id (here 60,000 x 2048 x 2048 bytes: a
    MemoryError that ended `forest build-dataset`)."""
    event = make_event(PRE, POST)
    side = 2048
    event.post_rgb = np.zeros((side, side, 3), np.uint8)
    event.post_labels = (np.arange(side * side).reshape(side, side) % 60000 + 1).astype(np.uint16)
    assert reason(event) is RejectReason.TOO_MANY_INSTANCES
    event = make_event(PRE, POST)
    event.pre_labels = event.pre_labels.copy()
    event.pre_labels[:8, :72] = np.arange(100, 172, dtype=np.uint16)[None]   # 72 more ids
    out = build_sample(event, CONFIG)
    assert out.reason is RejectReason.TOO_MANY_INSTANCES, out
    assert out.detail.startswith('pre_labels: ') and f'more than {MAX_INSTANCES}' in out.detail


def test_size_mismatch():
    event = make_event(PRE, POST)
    event.post_labels = event.post_labels[:, :-4]
    assert reason(event) is RejectReason.SIZE_MISMATCH
    event = make_event(PRE, POST)
    event.pre_rgb = event.pre_rgb[:-1]
    assert reason(event) is RejectReason.SIZE_MISMATCH


def test_nan_boxes():
    event = make_event(PRE, POST)
    vec = event.intent.as_vector()
    vec[2] = np.nan
    out = match_post_to_pre(event.pre_rgb, event.pre_labels, event.post_rgb, event.post_labels,
                            vec, CONFIG)
    assert isinstance(out, Rejection) and out.reason is RejectReason.BAD_INTENT
    assert 'non-finite' in out.detail
    event.intent = vec  # a reader that skipped validation
    assert reason(event) is RejectReason.BAD_INTENT
    assert coerce_intent([0, 0.5, 0.5, 0.2, 0.9, 0, 0, 0, 0]).reason is RejectReason.BAD_INTENT


def test_no_post_image():
    event = make_event(PRE, POST)
    event.post_rgb = None
    assert reason(event) is RejectReason.NO_POST_IMAGE


def test_consistency_large_displacement():
    # The green item jumps from the right wall to the left wall.
    post = [(5, 50, 40, 70, GREEN), (60, 40, 30, 80, BLUE), (5, 60, 30, 60, RED)]
    pre = [(10, 60, 30, 60, RED), (138, 50, 40, 70, GREEN)]
    assert reason(make_event(pre, post)) is RejectReason.LARGE_DISPLACEMENT


def test_consistency_area_change():
    post = [(125, 100, 40, 8, GREEN), (60, 40, 30, 80, BLUE), (5, 60, 30, 60, RED)]
    assert reason(make_event(PRE, post)) is RejectReason.AREA_CHANGE


def test_consistency_new_item_far_from_intent():
    event = make_event(PRE, POST, placement=(0.9, 0.0, 1.0, 0.05))
    assert reason(event) is RejectReason.NEW_ITEM_OFF_INTENT


def test_bad_induct():
    event = make_event(PRE, POST)
    event.induct_rgb = np.full((40, 40, 3), 90, np.uint8)
    assert reason(event) is RejectReason.BAD_INDUCT


def test_no_masks_and_no_segmenter_is_a_clear_error():
    event = make_event(PRE, POST)
    event.pre_labels = None
    with pytest.raises(InvalidInputError, match='no segmenter'):
        build_sample(event, CONFIG)


def test_segmenter_plugs_in():
    event = make_event(PRE, POST)
    labels = {id(event.pre_rgb): event.pre_labels, id(event.post_rgb): event.post_labels}
    event.pre_labels = event.post_labels = None
    sample = build_sample(event, CONFIG, segmenter=lambda rgb: labels[id(rgb)])
    assert isinstance(sample, Sample) and sample.n_slots == 3


def test_counter_summary_lists_every_reason():
    counter = RejectionCounter()
    counter.add(Rejection(RejectReason.COUNT_MISMATCH, 'x'))
    summary = counter.summary()
    assert summary['count_mismatch'] == 1 and set(summary) == {r.value for r in RejectReason}
