# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""IoU, pairwise IoU, N-IoU and O-IoU on hand-made masks with known answers."""

import numpy as np
import pytest

from forest_model.geometry import iou, iou_matrix, n_iou, o_iou

R = 8


def test_iou_exactly_half():
    a = np.zeros((R, R), bool)
    b = np.zeros((R, R), bool)
    a[0:4, 0:4] = True
    b[0:4, 0:2] = True  # inside a, half its area
    assert iou(a, b) == 0.5
    c = np.zeros((R, R), bool)
    c[0:4, 2:6] = True  # overlaps a on 8 of a 24-pixel union
    assert iou(a, c) == pytest.approx(1 / 3)


def test_empty_prediction_scores_zero_and_empty_both_one():
    gt = np.zeros((R, R), bool)
    gt[2:4, 2:4] = True
    assert iou(np.zeros_like(gt), gt) == 0.0
    assert iou(np.zeros_like(gt), np.zeros_like(gt)) == 1.0


def test_n_and_o_iou_use_slot_zero_and_the_rest():
    gt = np.zeros((3, R, R), bool)
    gt[0, 0:2, 0:2] = True
    gt[1, 4:8, 0:2] = True
    gt[2, 4:8, 4:8] = True
    pred = gt.copy()
    pred[0] = False               # N-IoU 0
    pred[2, 4:8, 4:6] = False     # item 2 at half: O-IoU = (1 + 0.5) / 2
    assert n_iou(pred, gt) == 0.0
    assert o_iou(pred, gt) == 0.75
    assert np.isnan(o_iou(pred[:1], gt[:1]))


def test_iou_matrix_agrees_with_iou_pair_by_pair():
    rng = np.random.default_rng(0)
    a = rng.random((3, R, R)) < 0.4
    b = rng.random((4, R, R)) < 0.4
    b[0] = False
    a[1] = False
    m = iou_matrix(a, b)
    assert m.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            assert m[i, j] == pytest.approx(iou(a[i], b[j]))
    assert iou_matrix(np.zeros((1, R, R), bool), np.zeros((1, R, R), bool))[0, 0] == 1.0
