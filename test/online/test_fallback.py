# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The fallback rule: switches a mode to CP+G on enough evidence only, back when FOREST is no
longer worse, each mode on its own (constructed score sequences)."""

import math

import pytest
from scipy import stats

from forest_model.errors import ConfigError
from forest_model.online.fallback import FallbackMonitor, FallbackRule, upper_bound
from forest_model.types import StowMode

DIRECT, SWEEP = StowMode.DIRECT_INSERT, StowMode.SWEEP_INSERT
# FOREST 0.1 below CP+G with a little spread: measured worse after a few stows.
WORSE = [(0.30 + 0.02 * (i % 3), 0.40 + 0.01 * (i % 2)) for i in range(40)]


def test_upper_bound_is_the_one_sided_student_t_bound():
    d = [-0.1, 0.05, -0.2, -0.05, 0.0]
    mean, sd = sum(d) / 5, stats.tstd(d)
    assert upper_bound(d, 0.9) == pytest.approx(mean + stats.t.ppf(0.9, 4) * sd / math.sqrt(5))
    assert upper_bound([-0.3], 0.9) == math.inf
    assert upper_bound([-0.3, -0.3], 0.9) == pytest.approx(-0.3)   # no spread: the mean


def test_switches_after_min_count_not_before():
    monitor = FallbackMonitor(FallbackRule(window=10, min_count=6, confidence=0.95))
    states = [monitor.add(SWEEP, f, b).state for f, b in WORSE[:8]]
    assert states == ['forest'] * 5 + ['fallback'] * 3
    assert monitor.falls_back(SWEEP) and not monitor.falls_back(DIRECT)
    c = monitor.comparison(SWEEP)
    assert c.count == 8 and c.upper_bound < 0
    assert c.mean_n_iou == pytest.approx(sum(f for f, _ in WORSE[:8]) / 8)
    assert 'with 95% confidence' in c.reason(monitor.rule)


def test_noise_and_ties_do_not_switch():
    monitor = FallbackMonitor(FallbackRule(window=20, min_count=5, confidence=0.95))
    # Differences -0.2, +0.2, ... mean 0 (noisy), then exact ties: never measured worse.
    for i in range(20):
        assert monitor.add(DIRECT, 0.5 + (0.1 if i % 2 else -0.1), 0.5).state == 'forest'
    for _ in range(20):
        assert monitor.add(DIRECT, 0.0, 0.0).state == 'forest'
    # Slightly worse on average but too noisy for 95 %: still FOREST.
    for i in range(20):
        c = monitor.add(DIRECT, 0.5 + (0.3 if i % 2 else -0.32), 0.5)
    assert c.mean_difference < 0 and c.upper_bound > 0 and c.state == 'forest'


def test_switches_back_when_forest_is_no_longer_worse_with_hysteresis():
    monitor = FallbackMonitor(FallbackRule(window=6, min_count=4, confidence=0.9))
    for f, b in WORSE[:6]:
        monitor.add(SWEEP, f, b)
    assert monitor.falls_back(SWEEP)
    # Equal scores push the window's mean up; while it is below 0 the mode stays on CP+G
    # even though the bound is no longer below 0 (hysteresis).
    held = []
    for _ in range(5):
        c = monitor.add(SWEEP, 0.4, 0.4)
        held.append((c.state, c.upper_bound >= 0))
    assert held[0] == ('fallback', False) and ('fallback', True) in held
    assert all(state == 'fallback' for state, _ in held)
    c = monitor.add(SWEEP, 0.4, 0.4)   # the last worse stow leaves the window: mean 0
    assert c.state == 'forest' and c.mean_difference == pytest.approx(0.0)
    assert not monitor.falls_back(SWEEP)


def test_modes_are_independent_and_margin_and_rule_changes_apply():
    monitor = FallbackMonitor(FallbackRule(window=8, min_count=4, confidence=0.9))
    for i in range(8):
        monitor.add(SWEEP, *WORSE[i])
        monitor.add(DIRECT, 0.5 + 0.01 * (i % 2), 0.4)   # FOREST better on direct inserts
    assert monitor.falls_back(SWEEP) and not monitor.falls_back(DIRECT)
    assert monitor.comparison(DIRECT).count == monitor.comparison(SWEEP).count == 8
    # FOREST must beat CP+G by 0.2: direct inserts (+0.1) fall back too, decided at once.
    monitor.set_rule(FallbackRule(window=8, min_count=4, confidence=0.9, margin=0.2))
    assert monitor.falls_back(DIRECT)
    # A margin of -0.5: FOREST is no longer worse by it anywhere.
    monitor.set_rule(FallbackRule(window=4, min_count=4, confidence=0.9, margin=-0.5))
    assert not monitor.falls_back(DIRECT) and not monitor.falls_back(SWEEP)
    assert monitor.comparison(SWEEP).count == 4   # the smaller window keeps the latest


@pytest.mark.parametrize('kwargs, field', [
    ({'window': 1}, 'window'), ({'window': 5, 'min_count': 6}, 'min_count'),
    ({'confidence': 0.5}, 'confidence'), ({'confidence': 1.0}, 'confidence'),
    ({'margin': 1.5}, 'margin')])
def test_rule_errors_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        FallbackRule(**kwargs)


def test_scores_must_be_finite():
    with pytest.raises(ValueError, match='finite'):
        FallbackMonitor().add(DIRECT, math.nan, 0.3)
