# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Copy-paste and copy-paste + gravity baselines (paper section 4.1).

Placement, exactly: the canonical new-item mask (``Sample.item``, R x R, already at the bin's
model pixel scale, so it is never scaled or rotated) is translated by a whole number of pixels
so that the centre of its bounding box lands on the centre of the placement box, the box
mapped to the R x R grid that covers the bin opening (pixel column = x * R, row = y * R, the
centre rounded to the nearest pixel). Pixels that fall off the grid are dropped. Pre-existing
items are copied unchanged (slots 1..S-1); the pasted item may overlap them (no interaction).

Gravity: the pasted item is then moved straight down, as a rigid block of pixels, by the
largest distance d >= 0 for which no item pixel enters an occupied pre-existing pixel lying
below that item column's lowest pixel, nor passes the floor (the last grid row). Pre-existing
pixels at or above an item column's lowest pixel are ignored, so an item pasted overlapping
a neighbour still falls until its underside meets something.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.types import StowIntent

__all__ = ['copy_paste', 'copy_paste_gravity', 'drop_distance', 'paste_in_box']


def _check(pre_slots: np.ndarray, item: np.ndarray) -> tuple[int, int]:
    if pre_slots.ndim != 3 or pre_slots.shape[1] != pre_slots.shape[2]:
        raise InvalidInputError(f'pre_slots: expected (S, R, R), got {pre_slots.shape}')
    if item.shape != pre_slots.shape[1:]:
        raise InvalidInputError(f'item: expected {pre_slots.shape[1:]}, got {item.shape}')
    if pre_slots.shape[0] < 1:
        raise InvalidInputError('pre_slots: needs slot 0 for the new item')
    return int(pre_slots.shape[0]), int(pre_slots.shape[1])


def paste_in_box(item: np.ndarray, placement_box: Sequence[float], resolution: int) -> np.ndarray:
    """Translate ``item`` so its bounding-box centre sits on the placement-box centre.

    :param item: (R, R) bool canonical new-item mask.
    :param placement_box: x1, y1, x2, y2 in normalized bin coordinates.
    :param resolution: R.
    :returns: (R, R) bool pasted mask (empty when the item is empty).
    """
    item = np.asarray(item, dtype=bool)
    out = np.zeros((resolution, resolution), dtype=bool)
    ys, xs = np.nonzero(item)
    if ys.size == 0:
        return out
    x1, y1, x2, y2 = (float(v) for v in placement_box)
    # Bounding-box centre of the item and box centre, both in pixel units (pixel i spans
    # [i, i + 1), so a box from column a to column b has centre (a + b + 1) / 2).
    item_cx = (xs.min() + xs.max() + 1) / 2.0
    item_cy = (ys.min() + ys.max() + 1) / 2.0
    dx = int(round(0.5 * (x1 + x2) * resolution - item_cx))
    dy = int(round(0.5 * (y1 + y2) * resolution - item_cy))
    nx, ny = xs + dx, ys + dy
    keep = (nx >= 0) & (nx < resolution) & (ny >= 0) & (ny < resolution)
    out[ny[keep], nx[keep]] = True
    return out


def drop_distance(mask: np.ndarray, obstacles: np.ndarray) -> int:
    """Rows ``mask`` can fall before touching ``obstacles`` below it or the floor.

    :param mask: (R, R) bool moving item.
    :param obstacles: (R, R) bool occupied pixels (union of the pre-existing items).
    """
    rows = mask.shape[0]
    cols = np.nonzero(mask.any(axis=0))[0]
    if cols.size == 0:
        return 0
    # Lowest item pixel per occupied column (row index grows downwards).
    bottom = rows - 1 - np.argmax(mask[::-1, cols], axis=0)  # (C,)
    below = obstacles[:, cols] & (np.arange(rows)[:, None] > bottom[None, :])  # (R, C)
    first_hit = np.where(below.any(axis=0), np.argmax(below, axis=0), rows)  # (C,)
    return int(max(0, (first_hit - bottom - 1).min()))


def copy_paste(pre_slots: np.ndarray, item: np.ndarray, intent: StowIntent | np.ndarray
               ) -> np.ndarray:
    """Copy-paste: (S, R, R) bool post state, slot 0 = item pasted in the placement box.

    :param pre_slots: (S, R, R) bool pre-stow slots (slot 0 empty).
    :param item: (R, R) bool canonical new-item mask.
    :param intent: StowIntent.as_vector() (9,) [mode, place x1 y1 x2 y2, sweep ...].
    """
    pre_slots = np.asarray(pre_slots, dtype=bool)
    _, res = _check(pre_slots, np.asarray(item))
    post = pre_slots.copy()
    post[0] = paste_in_box(item, np.asarray(intent, dtype=np.float64)[1:5], res)
    return post


def copy_paste_gravity(pre_slots: np.ndarray, item: np.ndarray,
                       intent: StowIntent | np.ndarray) -> np.ndarray:
    """Copy-paste + gravity: the pasted item dropped until it rests on the floor or an item."""
    post = copy_paste(pre_slots, item, intent)
    obstacles = post[1:].any(axis=0)  # (R, R)
    d = drop_distance(post[0], obstacles)
    if d:
        post[0] = np.roll(post[0], d, axis=0)  # no wrap: d never passes the floor
    return post
