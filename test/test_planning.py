# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Candidate intents from masks, and the planner's choice."""

import numpy as np
import pytest

from forest_model.errors import InvalidInputError
from forest_model.planning import choose, free_gaps, propose_candidates
from forest_model.types import StowMode

R = 64


def _state(spans):
    slots = np.zeros((len(spans) + 1, R, R), bool)
    for k, (a, b) in enumerate(spans, start=1):
        slots[k, 20:, a:b] = True
    return slots


def _item(width, height):
    item = np.zeros((R, R), bool)
    item[32 - height // 2:32 - height // 2 + height, 32 - width // 2:32 - width // 2 + width] = 1
    return item


def test_free_gaps():
    occ = np.zeros(8, bool)
    occ[2:4] = True
    occ[7] = True
    assert free_gaps(occ) == [(0.0, 0.25), (0.5, 0.875)]


def test_direct_candidates_only_where_the_item_fits():
    slots = _state([(0, 20), (30, 64)])          # one gap: columns 20..30 (10 px)
    cands = propose_candidates(slots, _item(8, 30), positions=5, sweeps=2)
    direct = [c for c in cands if c.mode == StowMode.DIRECT_INSERT]
    sweeps = [c for c in cands if c.mode == StowMode.SWEEP_INSERT]
    assert len(sweeps) == 2 and 1 <= len(direct) <= 3
    for c in direct:
        x1, y1, x2, y2 = c.placement_box
        assert 20 / R - 1e-6 <= x1 and x2 <= 30 / R + 1e-6 and y2 == 1.0
        assert y1 == pytest.approx(1 - (30 / R + 0.05), abs=1e-6)
    # too wide for any gap: sweeps only, never empty
    wide = propose_candidates(slots, _item(20, 30), positions=5, sweeps=0)
    assert wide and all(c.mode == StowMode.SWEEP_INSERT for c in wide)
    for c in wide:
        sx1, _, sx2, _ = c.sweep_box
        px1, _, px2, _ = c.placement_box
        assert sx1 <= px1 and px2 <= sx2 + 1e-6     # placement inside the swept span


def test_choose_prefers_higher_dlo_and_confidence():
    slots = _state([(0, 10)])
    cands = propose_candidates(slots, _item(8, 20), positions=3, sweeps=1)
    dlo = [-0.10, -0.05, -0.05, float('nan')][:len(cands)]
    conf = [0.9, 0.2, 0.9, 1.0][:len(cands)]
    choice = choose(cands, dlo, conf, confidence_weight=0.02)
    assert choice.index == 2 and choice.reason.startswith('candidate 2')
    with pytest.raises(InvalidInputError):
        choose(cands, [float('nan')] * len(cands), conf[:len(cands)])
    with pytest.raises(InvalidInputError):
        choose([], [], [])
