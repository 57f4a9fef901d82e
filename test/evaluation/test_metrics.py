# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Size and difficulty buckets, the IoU table and the regression on known answers."""

import numpy as np
import pytest

from forest_model.evaluation.metrics import (
    difficulty_bucket,
    linear_fit,
    post_iou_table,
    size_buckets,
    size_ratio,
)

R = 8


def test_size_ratio_is_area_over_bin_area():
    m = np.zeros((R, R), bool)
    m[:2, :4] = True
    assert size_ratio(m) == 8 / 64


def test_size_bucket_boundaries_are_the_tercile_quantiles():
    sizes = np.arange(1, 10, dtype=float)  # q1 = 11/3, q2 = 19/3
    labels, (q1, q2) = size_buckets(sizes)
    assert q1 == pytest.approx(1 + 8 / 3) and q2 == pytest.approx(1 + 16 / 3)
    assert labels == ['small'] * 3 + ['medium'] * 3 + ['large'] * 3
    labels, (q1, q2) = size_buckets([0.1, 0.1, 0.1, 0.1])
    assert labels == ['medium'] * 4  # all equal to both quantiles


def test_difficulty_thresholds():
    assert difficulty_bucket(0.0) == 'surprise'
    assert difficulty_bucket(0.0499) == 'surprise'
    assert difficulty_bucket(0.05) == 'non_obvious'
    assert difficulty_bucket(0.60) == 'non_obvious'
    assert difficulty_bucket(0.6001) == 'obvious'


def test_linear_fit_recovers_a_synthetic_line():
    x = np.linspace(-0.2, 0.0, 50)
    fit = linear_fit(x, 0.01 + 0.8 * x)
    assert fit.slope == pytest.approx(0.8) and fit.intercept == pytest.approx(0.01)
    assert fit.r2 == pytest.approx(1.0) and fit.n == 50
    rng = np.random.default_rng(0)
    noisy = 0.5 * x + rng.normal(0, 0.02, x.size)
    fit = linear_fit(x, noisy)
    pred = fit.intercept + fit.slope * x
    expected_r2 = 1 - np.sum((noisy - pred) ** 2) / np.sum((noisy - noisy.mean()) ** 2)
    assert fit.r2 == pytest.approx(expected_r2) and 0 < fit.r2 < 1
    assert np.isnan(linear_fit([1.0, 1.0], [0.0, 1.0]).slope)


def test_post_iou_table_groups_by_mode_size_and_difficulty():
    modes = [0, 0, 0, 1, 1, 1]
    sizes = [0.1, 0.2, 0.3, 0.1, 0.2, 0.3]
    scores = {'copy_paste': {'n_iou': [0.0, 0.5, 0.9, 0.01, 0.02, 0.7],
                             'o_iou': [1.0, 1.0, 1.0, 0.5, float('nan'), 0.5]},
              'forest': {'n_iou': [0.6, 0.7, 0.8, 0.3, 0.4, 0.5],
                         'o_iou': [1.0, 0.9, 0.8, 0.7, 0.6, 0.5]}}
    table = post_iou_table(modes, sizes, scores)
    di = table['direct_insert']
    assert di['count'] == 3
    assert di['bucket_counts']['difficulty'] == {'surprise': 1, 'non_obvious': 1, 'obvious': 1}
    assert di['methods']['forest']['size'] == pytest.approx(
        {'small': 0.6, 'medium': 0.7, 'large': 0.8})
    assert di['methods']['forest']['difficulty']['surprise'] == pytest.approx(0.6)
    si = table['sweep_insert']
    assert si['methods']['copy_paste']['o_iou'] == 0.5  # NaN skipped
    assert si['methods']['forest']['difficulty']['surprise'] == pytest.approx(0.35)
    assert si['bucket_counts']['difficulty']['non_obvious'] == 0
    assert np.isnan(si['methods']['forest']['difficulty']['non_obvious'])
