# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Mask overlap: IoU of two masks, pairwise IoU, N-IoU and O-IoU of slot stacks (section 4.1)."""

from __future__ import annotations

import numpy as np

from forest_model.errors import InvalidInputError

__all__ = ['iou', 'iou_matrix', 'n_iou', 'o_iou']


def iou(pred: np.ndarray, gt: np.ndarray) -> float:
    """Intersection over union of two boolean masks; 1.0 when both are empty."""
    pred = np.asarray(pred, dtype=bool)
    gt = np.asarray(gt, dtype=bool)
    if pred.shape != gt.shape:
        raise InvalidInputError(f'iou: shapes differ, {pred.shape} vs {gt.shape}')
    union = np.count_nonzero(pred | gt)
    if union == 0:
        return 1.0
    return float(np.count_nonzero(pred & gt) / union)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, R, R) and (M, R, R) masks -> (N, M); 1.0 where both are empty."""
    fa = np.asarray(a, dtype=bool).reshape(len(a), -1).astype(np.float32)  # (N, P)
    fb = np.asarray(b, dtype=bool).reshape(len(b), -1).astype(np.float32)  # (M, P)
    inter = fa @ fb.T  # (N, M)
    union = fa.sum(1)[:, None] + fb.sum(1)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def _check_slots(pred: np.ndarray, gt: np.ndarray) -> None:
    if pred.ndim != 3 or pred.shape != gt.shape:
        raise InvalidInputError(f'slots: expected equal (S, R, R), got {pred.shape} vs {gt.shape}')


def n_iou(pred_slots: np.ndarray, gt_slots: np.ndarray) -> float:
    """N-IoU: IoU of the new item (slot 0)."""
    _check_slots(pred_slots, gt_slots)
    return iou(pred_slots[0], gt_slots[0])


def o_iou(pred_slots: np.ndarray, gt_slots: np.ndarray) -> float:
    """O-IoU: mean IoU over the pre-existing items (slots 1..S-1); NaN when there are none."""
    _check_slots(pred_slots, gt_slots)
    if pred_slots.shape[0] < 2:
        return float('nan')
    return float(np.mean([iou(p, g) for p, g in zip(pred_slots[1:], gt_slots[1:])]))
