# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Hungarian matching: each prior decisive in a hand-built case; end to end on rendered scenes."""

import numpy as np
import pytest

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.stage1 import MatchConfig, Stage1Config, match_items, match_post_to_pre
from forest_model.stage1.matching import order_prior, position_prior
from forest_model.types import StowIntent, StowMode

from .stage1_scenes import BLUE, GREEN, POST, PRE, RED, render


def unit(*rows):
    e = np.asarray(rows, dtype=np.float32)
    return e / np.linalg.norm(e, axis=1, keepdims=True)


DIRECT = StowIntent(StowMode.DIRECT_INSERT, (0.6, 0.4, 0.8, 1.0))


def test_position_prior_decides_between_look_alikes():
    # One pre item at x=0.2; after the stow two identical-looking instances: the pre item
    # (unmoved, but its embedding drifted) and the new item right inside the placement box.
    pre = unit([1, 0.0])
    post = unit([1, 0.3], [1, 0.05])  # post 1 (the new item) looks MORE like the pre item
    pre_c = np.array([[0.2, 0.7]])
    post_c = np.array([[0.2, 0.7], [0.7, 0.7]])
    without = match_items(pre, post, pre_c, post_c, DIRECT, MatchConfig(lambda_pos=0.0))
    assert without.new_post == 0  # appearance alone picks the wrong instance
    with_prior = match_items(pre, post, pre_c, post_c, DIRECT, MatchConfig())
    assert with_prior.new_post == 1 and with_prior.post_of_pre.tolist() == [0]


def test_order_prior_decides_between_identical_items():
    # Two identical pre items (left, right); after the stow both shifted right by 0.1 and a
    # distinct new item appears far left; appearance slightly favours swapping them.
    pre = unit([1, 0, 0], [1, 0, 0])
    post = unit([0, 0, 1], [1, 0.02, 0], [1, 0, 0])
    pre_c = np.array([[0.3, 0.7], [0.6, 0.7]])
    post_c = np.array([[0.05, 0.7], [0.4, 0.7], [0.7, 0.7]])
    pre[1] = unit([1, 0.02, 0])[0]
    intent = StowIntent(StowMode.DIRECT_INSERT, (0.0, 0.4, 0.1, 1.0))
    without = match_items(pre, post, pre_c, post_c, intent, MatchConfig(lambda_ord=0.0))
    assert without.post_of_pre.tolist() == [2, 1]  # swapped: order broken
    with_prior = match_items(pre, post, pre_c, post_c, intent, MatchConfig())
    assert with_prior.post_of_pre.tolist() == [1, 2] and with_prior.new_post == 0


def test_order_prior_skipped_with_single_pre_item():
    assert np.all(order_prior(np.array([0.5]), np.array([0.1, 0.9])) == 0)
    ranks = order_prior(np.array([0.1, 0.9]), np.array([0.1, 0.5, 0.9]))
    assert np.allclose(ranks, [[0, 0.5, 1], [1, 0.5, 0]])


def test_position_prior_uses_nearer_of_placement_and_sweep():
    sweep = StowIntent(StowMode.SWEEP_INSERT, (0.0, 0.0, 0.2, 0.2), (0.8, 0.8, 1.0, 1.0))
    phi = position_prior(np.array([[0.1, 0.1], [0.9, 0.9], [0.5, 0.5]]), sweep, 0.1)
    assert phi[0] == pytest.approx(1.0) and phi[1] == pytest.approx(1.0)
    assert phi[2] == pytest.approx(np.exp(-np.hypot(0.4, 0.4) / 0.1))


def test_match_needs_one_more_post_instance():
    with pytest.raises(InvalidInputError, match='N_post'):
        match_items(unit([1, 0]), unit([1, 0]), np.zeros((1, 2)), np.zeros((1, 2)), DIRECT)
    with pytest.raises(ConfigError, match='sigma'):
        MatchConfig(sigma_pos=0)


def test_empty_bin_new_item_is_the_only_instance():
    pre_rgb, pre_labels = render([])
    post_rgb, post_labels = render([(60, 40, 30, 80, BLUE)])
    result = match_post_to_pre(pre_rgb, pre_labels, post_rgb, post_labels,
                               StowIntent(StowMode.DIRECT_INSERT, (0.3, 0.3, 0.5, 1.0)))
    assert result.pre_slots.shape == (1, 64, 64) and not result.pre_slots.any()
    assert result.post_slots[0].sum() > 0 and result.match.new_post == 0


def test_end_to_end_match_on_rendered_scene_under_light_change():
    pre_rgb, pre_labels = render(PRE, seed=1)
    post_rgb, post_labels = render(POST, seed=2, gain=0.8)
    intent = StowIntent(StowMode.DIRECT_INSERT, (0.3, 0.3, 0.5, 1.0))
    result = match_post_to_pre(pre_rgb, pre_labels, post_rgb, post_labels, intent,
                               Stage1Config(resolution=32))
    # post labels: 1 green, 2 blue (new), 3 red; pre labels: 1 red, 2 green.
    assert result.post_ids[result.match.new_post] == 2
    assert result.post_ids[result.match.post_of_pre].tolist() == [3, 1]
    assert result.post_slots.shape == (3, 32, 32)
    # Slot k is the same item before and after (the red item barely moves).
    iou = (result.pre_slots[1] & result.post_slots[1]).sum() / (
        result.pre_slots[1] | result.post_slots[1]).sum()
    assert iou > 0.6
    assert result.match.cost.shape == (2, 3)
    _ = GREEN, RED
