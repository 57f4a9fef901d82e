# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Ranking on branched stows: the metrics, the methods, and `forest eval` on a branched bag."""

import json

import numpy as np
import pytest

from forest_model.bag import BagWriter
from forest_model.cli import main
from forest_model.errors import InvalidInputError
from forest_model.evaluation.closed_loop import heuristic_policy
from forest_model.evaluation.ranking import (
    RANKING_MODES,
    ForestView,
    _score,
    branched_states,
    leftmost_values,
    rank_methods,
    ranking_metrics,
    ranking_rows,
)
from forest_model.evaluation.run import EvalConfig, evaluate
from forest_model.online.pod_value import FEATURES
from forest_model.sim import SimConfig, generate_events


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('ranking') / 'branched'
    with BagWriter(path) as w:
        for e in generate_events(48, 33, config=SimConfig(height_px=64, branches=4),
                                 progress=False):
            w.write_event(e)
    return path


def test_scores_of_a_perfect_and_a_reversed_ranking():
    realized = np.array([0.01, -0.02, 0.05, 0.0])
    assert _score(realized * 3 + 1, realized) == (pytest.approx(1.0), 1.0, 0.0)
    rho, top1, regret = _score(-realized, realized)
    assert rho == pytest.approx(-1.0) and top1 == 0.0 and regret == pytest.approx(0.07)
    assert np.isnan(_score(np.zeros(4), realized)[0])      # constant values: no Spearman


def test_states_are_the_groups_and_the_leftmost_rule_picks_as_the_heuristic(bag):
    states, counts = branched_states([bag], induct_px_per_m=400.0)
    assert len(states) >= 8 and counts['states'] == len(states)
    for s in states:
        assert len(s.candidates) == s.realized.shape[0] == s.repeat.shape[0] >= 2
        assert s.pre_slots.shape[1:] == s.item.shape == (64, 64) and s.item.any()
        assert int(np.argmax(leftmost_values(s))) == heuristic_policy(s).index
        assert 0.0 <= s.fill <= 1.0


def test_metrics_name_every_method_and_mode(bag, engine):
    states, _ = branched_states([bag], induct_px_per_m=400.0)
    methods = rank_methods(view=ForestView(engine, 2, 2))
    assert list(methods) == ['heuristic', 'cp_gravity', 'forest', 'oracle']
    rows = ranking_rows(states, methods, progress=False)
    got = ranking_metrics(rows)
    assert set(got['ranking']) == set(methods)
    for per in got['ranking'].values():
        assert set(per) == set(RANKING_MODES)
        entry = per['all']
        assert entry['states'] > 0 and 0.0 <= entry['top1'] <= 1.0 and entry['regret_m'] >= 0
        assert -1.0 <= entry['spearman'] <= 1.0
        lo, hi = entry['interval']['top1']
        assert lo <= entry['top1'] <= hi
    # paired by state: forest against each other method
    assert set(got['paired']) == {f'forest - {m}' for m in methods if m != 'forest'}


def test_forest_eval_scores_ranking_only_on_branched_bags(bag, tmp_path):
    got = evaluate(EvalConfig(bags=(str(bag),), out=tmp_path / 'b', use_dlo=False,
                              multistow=False, qualitative=0))
    on_disk = json.loads((tmp_path / 'b' / 'metrics.json').read_text())
    assert set(on_disk['ranking']) == {'heuristic', 'cp_gravity', 'oracle'}
    assert on_disk['ranking']['oracle']['all']['states'] == got['ranking']['oracle']['all'][
        'states'] > 0
    assert 'Ranking' in (tmp_path / 'b' / 'report.md').read_text()
    assert str(tmp_path / 'b' / 'ranking.png') in got['plots']
    plain = evaluate(EvalConfig(bags=('bags/sample_test',), out=tmp_path / 'p', use_dlo=False,
                                multistow=False, qualitative=0, max_events=10))
    assert 'ranking' not in plain
    # an ordinary bag before the branched one: the branched states are still ranked
    mixed = evaluate(EvalConfig(bags=('bags/sample_test', str(bag)), out=tmp_path / 'm',
                                use_dlo=False, multistow=False, qualitative=0, max_events=10))
    assert mixed['ranking']['oracle']['all']['states'] == got['ranking']['oracle']['all'][
        'states']


def test_saved_ranking_data_trains_a_value_head_that_eval_ranks_with(bag, tiny_checkpoint,
                                                                      tmp_path):
    npz = tmp_path / 'ranking.npz'
    evaluate(EvalConfig(bags=(str(bag),), out=tmp_path / 'a', checkpoint=str(tiny_checkpoint),
                        protocol='product', sampling={'steps': 2, 'samples': 2},
                        use_dlo=False, multistow=False, qualitative=0, max_events=8,
                        save_ranking=str(npz)))
    with np.load(npz) as d:
        data = {k: d[k] for k in d}
    n = len(data['y'])
    assert data['x'].shape == (n, len(FEATURES)) and np.isfinite(data['x']).all()
    assert data['group'].shape == data['mode'].shape == data['y_repeat'].shape == (n,)
    assert len(np.unique(data['group'])) >= 8
    head = tmp_path / 'value.pt'
    assert main(['train-value', str(npz), '--out', str(head), '--steps', '20',
                 '--no-progress']) == 0
    got = evaluate(EvalConfig(bags=(str(bag),), out=tmp_path / 'b',
                              checkpoint=str(tiny_checkpoint), protocol='product',
                              sampling={'steps': 2, 'samples': 2}, use_dlo=False,
                              multistow=False, qualitative=0, max_events=8,
                              value_head=str(head)))
    assert got['ranking']['forest_value']['all']['states'] == \
        got['ranking']['forest']['all']['states'] > 0


def test_value_head_without_a_checkpoint_is_refused(bag, tmp_path):
    with pytest.raises(InvalidInputError, match='--checkpoint'):
        evaluate(EvalConfig(bags=(str(bag),), out=tmp_path / 'c', use_dlo=False,
                            multistow=False, qualitative=0, save_ranking=str(tmp_path / 'x')))
