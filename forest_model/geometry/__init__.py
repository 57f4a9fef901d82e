# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Mask geometry, the bottom layer: IoU (overlap), copy-paste (+ gravity) (paste), LO (lo).

Plain numpy; imports nothing of forest_model but ``errors`` and ``types``, so every layer above
may use it. ``candidates``: the planner's candidate intents laid out on the masks.
"""

from forest_model.geometry.lo import (
    MIN_GAP_M,
    capacity_from_gaps,
    capacity_from_masks,
    capacity_from_state,
    gaps_from_masks,
    lo_from_gaps,
    lo_from_masks,
    lo_from_state,
)
from forest_model.geometry.overlap import iou, iou_matrix, n_iou, o_iou
from forest_model.geometry.paste import copy_paste, copy_paste_gravity, drop_distance, paste_in_box

__all__ = [
    'MIN_GAP_M',
    'capacity_from_gaps',
    'capacity_from_masks',
    'capacity_from_state',
    'copy_paste',
    'copy_paste_gravity',
    'drop_distance',
    'gaps_from_masks',
    'iou',
    'iou_matrix',
    'lo_from_gaps',
    'lo_from_masks',
    'lo_from_state',
    'n_iou',
    'o_iou',
    'paste_in_box',
]
