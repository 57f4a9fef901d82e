# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Candidate intents from masks, and the planner's choice under its objective."""

import numpy as np
import pytest

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.planning import (
    PLANNER_OBJECTIVE,
    Objective,
    choose,
    free_gaps,
    propose_candidates,
)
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
    for objective in (Objective(dlo='learned'), Objective()):   # either DLO, the same rule
        choice = choose(cands, dlo, conf, dlo_geometric_m=dlo, objective=objective)
        assert choice.index == 2 and choice.reason.startswith('candidate 2')
    with pytest.raises(InvalidInputError):
        choose(cands, [float('nan')] * len(cands), conf[:len(cands)],
               objective=Objective(dlo='learned'))
    with pytest.raises(InvalidInputError):
        choose([], [], [])


def _direct_and_sweeps():
    cands = propose_candidates(_state([(0, 10)]), _item(8, 20), positions=2, sweeps=2)
    assert [c.mode for c in cands] == [StowMode.DIRECT_INSERT] * 2 + [StowMode.SWEEP_INSERT] * 2
    return cands


def test_default_objective_is_the_planners_rule():
    assert PLANNER_OBJECTIVE == Objective('geometric', 0.02, 0.0) == Objective()
    cands = _direct_and_sweeps()
    rng = np.random.default_rng(0)
    for _ in range(20):
        learned, geo, conf = rng.normal(-0.08, 0.03, 4), rng.normal(-0.08, 0.03, 4), rng.random(4)
        choice = choose(cands, learned, conf, dlo_geometric_m=geo)
        assert choice.index == int(np.argmax(geo + 0.02 * conf))
        assert choice.score == pytest.approx(float(np.max(geo + 0.02 * conf)))
    assert 'by geometric DLO + 0.02 x confidence' in choice.reason
    assert 'sweep' not in choice.reason.split(' by ')[1]   # no sweep term when it costs 0


def test_a_sweep_cost_flips_the_choice_to_a_direct_insert():
    cands = _direct_and_sweeps()
    dlo, conf = [-0.09, -0.08, -0.05, -0.10], [0.5, 0.5, 0.5, 0.5]
    learned = Objective(dlo='learned')
    assert choose(cands, dlo, conf, objective=learned).index == 2   # the sweep keeps most LO
    cost = Objective(dlo='learned', sweep_cost_m=0.035)
    choice = choose(cands, dlo, conf, objective=cost)
    assert choice.index == 1 and choice.reason.startswith('candidate 1 (direct insert')
    assert '- 0.035 m per sweep' in choice.reason
    assert 'next: candidate 2' in choice.reason and 'sweep cost 0.035 m' in choice.reason
    assert choice.score == pytest.approx(-0.08 + 0.02 * 0.5)
    assert choose(cands, dlo, conf,
                  objective=Objective(dlo='learned', sweep_cost_m=0.02)).index == 2
    assert choose(cands, dlo, conf, dlo_geometric_m=dlo,
                  objective=Objective(sweep_cost_m=0.035)).index == 1   # geometric alike


def test_geometric_and_learned_objectives_pick_where_they_disagree():
    cands = _direct_and_sweeps()
    learned, geometric, conf = [-0.05, -0.09, -0.07, -0.08], [-0.10, -0.04, -0.07, -0.08], [1] * 4
    assert choose(cands, learned, conf, dlo_geometric_m=geometric,
                  objective=Objective(dlo='learned')).index == 0
    choice = choose(cands, learned, conf, dlo_geometric_m=geometric)
    assert choice.index == 1 and 'geometric DLO -0.040 m' in choice.reason
    # a candidate with no finite geometric DLO is never picked under that objective
    geometric[1] = float('nan')
    assert choose(cands, learned, conf, dlo_geometric_m=geometric,
                  objective=Objective(dlo='geometric')).index == 2
    with pytest.raises(InvalidInputError, match='dlo_geometric_m'):
        choose(cands, learned, conf, objective=Objective(dlo='geometric'))


@pytest.mark.parametrize('kwargs, field', [({'dlo': 'best'}, 'objective.dlo'),
                                           ({'dlo': 'Learned'}, 'objective.dlo'),
                                           ({'confidence_weight': -0.1},
                                            'objective.confidence_weight'),
                                           ({'sweep_cost_m': float('nan')},
                                            'objective.sweep_cost_m')])
def test_invalid_objective_is_an_error_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field) as info:
        Objective(**kwargs)
    assert repr(next(iter(kwargs.values()))) in str(info.value)
