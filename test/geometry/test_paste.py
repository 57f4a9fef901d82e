# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Copy-paste and copy-paste + gravity on hand-made masks with known answers."""

import numpy as np
import pytest

from forest_model.errors import InvalidInputError
from forest_model.geometry import copy_paste, copy_paste_gravity, drop_distance

R = 16


def _intent(box, mode=0.0):
    return np.array([mode, *box, 0, 0, 0, 0], dtype=np.float32)


def _item(h, w):
    item = np.zeros((R, R), dtype=bool)
    top, left = (R - h) // 2, (R - w) // 2
    item[top:top + h, left:left + w] = True
    return item


def test_copy_paste_centres_item_in_box_and_keeps_pre_items():
    pre = np.zeros((2, R, R), dtype=bool)
    pre[1, 12:16, 0:4] = True
    # Box columns 8..12, rows 2..6 -> centre (10, 4); a 2x4 item lands at rows 3-4, cols 8-11.
    post = copy_paste(pre, _item(2, 4), _intent((0.5, 0.125, 0.75, 0.375)))
    expected = np.zeros((R, R), dtype=bool)
    expected[3:5, 8:12] = True
    np.testing.assert_array_equal(post[0], expected)
    np.testing.assert_array_equal(post[1], pre[1])
    assert post.dtype == bool and post.shape == (2, R, R)


def test_copy_paste_clips_at_the_grid_edge():
    post = copy_paste(np.zeros((1, R, R), bool), _item(4, 4), _intent((0.9, 0.9, 1.0, 1.0)))
    # Centre (15.2, 15.2) -> the 4x4 item keeps only its rows/cols that stay on the grid.
    assert 0 < post[0].sum() < 16
    assert post[0, R - 1, R - 1]


def test_gravity_drops_to_the_floor_in_an_empty_bin():
    post = copy_paste_gravity(np.zeros((1, R, R), bool), _item(2, 4),
                              _intent((0.5, 0.125, 0.75, 0.375)))
    expected = np.zeros((R, R), dtype=bool)
    expected[R - 2:R, 8:12] = True
    np.testing.assert_array_equal(post[0], expected)


def test_gravity_drops_onto_a_known_item():
    pre = np.zeros((2, R, R), dtype=bool)
    pre[1, 10:16, 9:11] = True  # a pillar, top row 10, under columns 9-10 of the item
    post = copy_paste_gravity(pre, _item(2, 4), _intent((0.5, 0.125, 0.75, 0.375)))
    expected = np.zeros((R, R), dtype=bool)
    expected[8:10, 8:12] = True  # rests with its lowest row just above the pillar top
    np.testing.assert_array_equal(post[0], expected)
    np.testing.assert_array_equal(post[1], pre[1])


def test_gravity_ignores_overlap_above_the_item_bottom():
    mask = np.zeros((R, R), bool)
    mask[4:8, 4:6] = True
    obstacles = np.zeros((R, R), bool)
    obstacles[0:6, 4:6] = True  # overlaps the item from above: not in its way down
    obstacles[12, 5] = True
    assert drop_distance(mask, obstacles) == 4


def test_empty_item_gives_empty_slot():
    post = copy_paste_gravity(np.zeros((1, R, R), bool), np.zeros((R, R), bool),
                              _intent((0.2, 0.2, 0.4, 0.4)))
    assert not post[0].any()


def test_shape_errors_name_the_field():
    with pytest.raises(InvalidInputError, match='item'):
        copy_paste(np.zeros((1, R, R), bool), np.zeros((8, 8), bool), _intent((0, 0, 1, 1)))
