# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Canonical new-item mask: invariant to the item's position and rotation; induct path."""

import cv2
import numpy as np
import pytest

from forest_model.errors import InvalidInputError
from forest_model.stage1 import canonicalize_item, item_from_induct, item_mask_from_induct
from forest_model.stage1.canonical import slot_states

R = 64
# An asymmetric L-shaped item (pixels at the model scale), so that a wrong flip shows.
SHAPE = np.array([[0, 0], [8, 0], [8, 18], [4, 18], [4, 4], [0, 4]], float) - [3, 7]


def draw(cx, cy, angle_deg, shape=SHAPE, size=R):
    t = np.deg2rad(angle_deg)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    pts = (shape @ rot.T + [cx, cy]) * 16  # 4 fractional bits
    img = np.zeros((size, size), np.uint8)
    cv2.fillPoly(img, [np.round(pts).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return img.astype(bool)


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def within_a_pixel(a, b):
    """Every pixel of a lies within one pixel of b and vice versa."""
    grow = np.ones((3, 3), np.uint8)
    near_b = cv2.dilate(b.astype(np.uint8), grow).astype(bool)
    near_a = cv2.dilate(a.astype(np.uint8), grow).astype(bool)
    return bool((a <= near_b).all() and (b <= near_a).all())


@pytest.mark.parametrize('shape', [SHAPE, np.array([[0, 0], [14, 0], [14, 6], [0, 6]], float)])
def test_invariant_to_position_and_rotation(shape):
    ref = canonicalize_item(draw(32, 32, 0, shape))
    ys, xs = np.nonzero(ref)
    long_side = np.ptp(shape, axis=0).max()
    assert abs(np.ptp(ys) + 1 - long_side) <= 2  # no scaling
    assert abs(xs.mean() + 0.5 - R / 2) < 1 and abs(ys.mean() + 0.5 - R / 2) < 1
    assert np.ptp(ys) > np.ptp(xs)  # principal axis upright
    rng = np.random.default_rng(0)
    for _ in range(20):
        cx, cy = rng.uniform(15, 49, 2)
        angle = rng.uniform(-180, 180)
        got = canonicalize_item(draw(cx, cy, angle, shape))
        assert within_a_pixel(got, ref), (cx, cy, angle)


def test_square_uses_min_area_rect():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float) - 5
    ref = canonicalize_item(draw(32, 32, 0, square))
    for angle in (17, 45, 70):
        assert within_a_pixel(canonicalize_item(draw(20, 40, angle, square)), ref), angle


def test_empty_mask_raises():
    with pytest.raises(InvalidInputError, match='empty'):
        canonicalize_item(np.zeros((R, R), bool))


def test_slot_states_order():
    pre = np.stack([np.eye(4, dtype=bool), np.ones((4, 4), bool)])
    post = np.stack([np.zeros((4, 4), bool), np.ones((4, 4), bool), np.eye(4, dtype=bool)])
    pre_slots, post_slots = slot_states(pre, post, np.array([2, 1]), 0)
    assert not pre_slots[0].any() and (pre_slots[1:] == pre).all()
    assert (post_slots == post[[0, 2, 1]]).all()


def test_induct_item_matches_the_in_bin_canonical_mask():
    # Item 0.12 m x 0.20 m; induct at 400 px/m on a green tray; bin 0.6 m x 0.4 m, R = 64.
    px_per_m, bw, bh = 400.0, 0.6, 0.4
    tray = np.zeros((140, 120, 3), np.uint8)
    tray[:] = (40, 170, 60)
    tray[30:110, 36:84] = (180, 60, 60)
    tray[50:60, 40:70] = (235, 235, 225)  # a label
    mask, rgb = item_from_induct(tray, induct_px_per_m=px_per_m, bin_width_m=bw,
                                 bin_height_m=bh, resolution=R)
    # The same item in the bin at model resolution: 0.12 m -> 12.8 cells, 0.20 m -> 32 cells.
    in_bin = np.zeros((R, R), bool)
    in_bin[10:42, 30:43] = True
    assert iou(mask, canonicalize_item(in_bin)) > 0.8
    assert rgb.shape == (R, R, 3) and (rgb[mask].mean(axis=0)[0] > 150)
    assert not rgb[~mask].any()
    only = item_mask_from_induct(tray, induct_px_per_m=px_per_m, bin_width_m=bw,
                                 bin_height_m=bh, resolution=R)
    assert (only == mask).all()
    with pytest.raises(InvalidInputError, match='no item'):
        item_mask_from_induct(np.full((50, 50, 3), 90, np.uint8), induct_px_per_m=px_per_m,
                              bin_width_m=bw, bin_height_m=bh, resolution=R)
    with pytest.raises(InvalidInputError, match='bin_width_m'):
        item_mask_from_induct(tray, induct_px_per_m=px_per_m, bin_width_m=float('nan'),
                              bin_height_m=bh, resolution=R)


@pytest.mark.parametrize('width, height', [(1, 41), (3, 45), (3, 61), (2, 30), (5, 33)])
@pytest.mark.parametrize('x0', [20, 21])
def test_thin_tall_upright_mask_is_copied_exactly(width, height, x0):
    # An upright thin item keeps its exact pixels (translated): no half-pixel resampling that
    # would widen it by a column or break it into offset pieces.
    mask = np.zeros((R, R), bool)
    y0 = (R - height) // 2 + 1
    mask[y0:y0 + height, x0:x0 + width] = True
    canon = canonicalize_item(mask)
    ys, xs = np.nonzero(canon)
    assert canon.sum() == mask.sum()
    assert (np.ptp(xs) + 1, np.ptp(ys) + 1) == (width, height)
    assert cv2.connectedComponents(canon.astype(np.uint8), connectivity=4)[0] == 2
    assert abs(xs.mean() + 0.5 - R / 2) <= 0.5 and abs(ys.mean() + 0.5 - R / 2) <= 0.5
