# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The pod protocol: capacity LO, the same pods and items for every policy, the oracle's
saved states, the pod choice, batched pod prediction and `forest plan-eval --pod`."""

import json

import numpy as np
import pytest
import torch

from forest_model.cli import main
from forest_model.errors import CheckpointError, InvalidInputError
from forest_model.evaluation.pod import (
    POD_POLICIES,
    PodConfig,
    build_pod,
    build_pod_policies,
    oracle_values,
    ranking_dataset,
    run_pod,
    run_pods,
)
from forest_model.evaluation.pod import _fill as fill_pod
import forest_model.evaluation.pod_eval as pod_eval
from forest_model.geometry import capacity_from_gaps, capacity_from_masks, lo_from_state
from forest_model.online.pod_value import FEATURES, PodValueHead, train_value_head
from forest_model.online.value_cli import ranking_scores
from forest_model.planning import Objective, choose_pod
from forest_model.types import StowIntent, StowMode

WIDTHS = (0.02, 0.2)
CFG = PodConfig(seed=2000, pods=1, bins=3, budget=4, oracle_seeds=1)


def test_capacity_counts_a_gap_by_the_items_that_fit_it():
    assert capacity_from_gaps([], WIDTHS) == 0.0
    assert capacity_from_gaps([(0.0, 0.025)], WIDTHS) == 0.0          # no item fits 1.5 cm
    assert capacity_from_gaps([(0.0, 0.5)], WIDTHS) == pytest.approx(0.5)   # every item fits
    mid = capacity_from_gaps([(0.0, 0.1)], WIDTHS)
    assert 0.0 < mid < 0.1
    # one wide gap is worth more than the same width in two halves
    assert capacity_from_gaps([(0, 0.2)], WIDTHS) > capacity_from_gaps([(0, 0.1), (0.1, 0.2)],
                                                                       WIDTHS)
    with pytest.raises(InvalidInputError, match='item_widths_m'):
        capacity_from_gaps([(0, 0.1)], (0.2, 0.1))


def test_capacity_of_masks_reads_the_free_columns():
    masks = np.zeros((1, 8, 100), bool)
    masks[0, :, 40:60] = True                              # 0.4 m each side of a 1 m bin
    assert capacity_from_masks(masks, 1.0, WIDTHS) == pytest.approx(
        capacity_from_gaps([(0.0, 0.4), (0.6, 1.0)], WIDTHS))


def test_every_policy_sees_the_same_pod_and_items():
    _, _, worlds_a = build_pod(CFG, 0)
    _, _, worlds_b = build_pod(CFG, 0)
    assert [w.bin.width_m for w in worlds_a] == [w.bin.width_m for w in worlds_b]
    assert [len(w.items) for w in worlds_a] == [len(w.items) for w in worlds_b]
    assert len({w.bin.width_m for w in worlds_a}) > 1, 'a pod mixes bin widths'
    policies = build_pod_policies(['heuristic_best_fit', 'random'])
    a, _ = run_pod(CFG, 0, 'heuristic_best_fit', policies['heuristic_best_fit'])
    b, _ = run_pod(CFG, 0, 'random', policies['random'])
    n = min(len(a), len(b))
    assert n >= 1
    # the item stream is the pod's, not the policy's (until one pod is over)
    assert [s.item_width_m for s in a[:n]] == [s.item_width_m for s in b[:n]]
    again, _ = run_pod(CFG, 0, 'heuristic_best_fit', policies['heuristic_best_fit'])
    assert [s.to_dict() | {'decision_ms': 0} for s in again] == \
        [s.to_dict() | {'decision_ms': 0} for s in a]


def test_the_oracle_leaves_every_bin_as_it_found_it():
    seen = {}

    def spy(state):
        before = [lo_from_state(w) for w in state.worlds]
        values = oracle_values(state)
        seen['lo'] = (before, [lo_from_state(w) for w in state.worlds])
        seen['sizes'] = ([len(v) for v in values], [len(v.candidates) for v in state.views])
        return build_pod_policies(['heuristic_best_fit'])['heuristic_best_fit'](state)

    eng, cell, worlds = build_pod(CFG, 0)
    fill_pod(CFG, 0, 'spy', spy, eng, cell, worlds, None)
    assert seen['lo'][0] == seen['lo'][1]
    assert seen['sizes'][0] == seen['sizes'][1]


def test_choose_pod_names_the_bin_and_its_candidate():
    a = [StowIntent(StowMode.DIRECT_INSERT, (0.0, 0.5, 0.3, 1.0))]
    b = [StowIntent(StowMode.DIRECT_INSERT, (0.1, 0.5, 0.4, 1.0)),
         StowIntent(StowMode.DIRECT_INSERT, (0.5, 0.5, 0.8, 1.0))]
    choice = choose_pod([a, [], b], [[0.0], [], [0.0, 0.0]], [[0.0], [], [0.0, 0.0]],
                        dlo_capacity_m=[[-0.2], [], [-0.1, -0.3]],
                        objective=Objective(dlo='capacity'), bin_names=['A', 'B', 'C'])
    assert (choice.bin, choice.index, choice.flat_index) == (2, 0, 1)
    assert choice.reason.startswith('bin C, candidate 0')
    with pytest.raises(InvalidInputError, match='dlo_capacity_m'):
        choose_pod([a, b], [[0.0], [0.0, 0.0]], [[0.0], [0.0, 0.0]],
                   dlo_capacity_m=[[0.0], [0.0]], objective=Objective(dlo='capacity'))
    with pytest.raises(InvalidInputError, match='no bin'):
        choose_pod([[], []], [[], []], [[], []], dlo_geometric_m=[[], []])


def test_predict_pod_answers_every_candidate_of_every_bin(engine):
    captured = {}

    def spy(state):
        captured['state'] = state
        return build_pod_policies(['heuristic_best_fit'])['heuristic_best_fit'](state)

    eng, cell, worlds = build_pod(CFG, 0)
    fill_pod(CFG, 0, 'spy', spy, eng, cell, worlds, None)
    views = captured['state'].views
    preds = engine.predict_pod([v.query for v in views], [v.candidates for v in views],
                               steps=1, samples=2, seed=0)
    assert [len(p) for p in preds] == [len(v.candidates) for v in views]
    for v, per in zip(views, preds):
        for f, intent in zip(per, v.candidates):
            assert f.intent == intent
            assert f.label_image.shape == v.query.pre_rgb.shape[:2]
            assert np.isfinite(f.dlo_geometric_m) and 0.0 <= f.confidence <= 1.0
    with pytest.raises(InvalidInputError, match='without candidate'):
        engine.predict_pod([views[0].query], [[]])


def test_plan_eval_pod_writes_the_keys_scripts_read(tmp_path, engine, monkeypatch):
    # every policy but FOREST with the shipped files (the forest policy: the small engine)
    real = pod_eval.load_pod_policies

    def small(names, *args, **kwargs):
        out = real(tuple(n for n in names if n != 'forest'), *args, **kwargs)
        if 'forest' in names:
            out['forest'] = build_pod_policies(['forest'], engine=engine, steps=1,
                                               samples=1)['forest']
        return out
    monkeypatch.setattr(pod_eval, 'load_pod_policies', small)
    out = tmp_path / 'pod'
    assert main(['plan-eval', '--pod', '--pods', '2', '--pod-bins', '3', '--pod-budget', '3',
                 '--seed', '2000', '--oracle-seeds', '1', '--out', str(out),
                 '--no-progress']) == 0
    metrics = json.loads((out / 'metrics.json').read_text())
    names = [p for p in POD_POLICIES if p != 'oracle_lo']
    assert sorted(metrics['pod']) == sorted(names)
    for p in names:
        for key in ('items_per_pod', 'failed_per_100'):
            e = metrics['pod'][p][key]
            assert e['lo'] <= e['mean'] <= e['hi']
    best = metrics['best_heuristic']
    assert best.startswith('heuristic_')
    assert set(metrics['vs_best_heuristic']) == set(names) - {best}
    assert set(metrics['vs_oracle']) == set(names) - {'oracle'}
    assert (out / 'report.md').read_text().startswith('# Pod protocol')
    assert (out / 'pod.png').stat().st_size > 0 and (out / 'example_pod.png').stat().st_size > 0
    assert metrics['protocol']['engine'] == 'pymunk' and metrics['protocol']['bins'] == 3


def test_plan_eval_pod_on_bullet(tmp_path):
    out = tmp_path / 'bullet'
    assert main(['plan-eval', '--pod', '--engine', 'bullet', '--pods', '1', '--pod-bins', '2',
                 '--pod-budget', '2', '--policies', 'heuristic_best_fit,oracle', '--out',
                 str(out), '--no-progress']) == 0
    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['protocol']['family'] == 'randomized'
    assert metrics['pod']['oracle']['stows'] >= 1


def test_plan_eval_pod_refuses_bad_input(tmp_path, capsys):
    capsys.readouterr()
    assert main(['plan-eval', '--pod', '--policies', 'heuristic', '--out', str(tmp_path)]) == 1
    assert "--policies: unknown ['heuristic']" in capsys.readouterr().err
    assert main(['plan-eval', '--pod', '--pod-bins', '0', '--out', str(tmp_path)]) == 1
    assert '--pod-bins: must be in [1, 32], got 0' in capsys.readouterr().err
    assert main(['plan-eval', '--pod', '--pod-objective', 'capacity',
                 '--pod-item-width-min-m', '0.3', '--pod-item-width-max-m', '0.1', '--out',
                 str(tmp_path)]) == 1
    assert 'item_width_min_m' in capsys.readouterr().err


def test_the_value_head_learns_an_order_and_loads_weights_only(tmp_path, engine):
    """Judged forest decisions -> ranking data -> a value head that ranks its own training
    states better than chance, saved and loaded (weights_only) with its feature list."""
    cfg = PodConfig(seed=5000, pods=2, bins=3, budget=3, oracle_seeds=1, judge=True)
    policies = build_pod_policies(['forest'], engine=engine, steps=1, samples=1,
                                  objective=Objective(dlo='capacity'))
    stows, _, _ = run_pods(cfg, lambda: policies, progress=False)
    data = ranking_dataset(stows)
    assert data['x'].shape == (len(data['y']), len(FEATURES))
    assert np.isfinite(data['x']).all() and len(np.unique(data['group'])) == len(stows)
    head = train_value_head(data['x'], data['y'], data['group'], progress=False)
    fitted = ranking_scores(head.value(data['x']), data['y'], data['group'])
    shuffled = ranking_scores(np.random.default_rng(0).permutation(data['y']), data['y'],
                              data['group'])
    assert fitted['regret_m'] <= shuffled['regret_m']
    head.save(tmp_path / 'v.pt', {'rows': len(data['y'])})
    again = PodValueHead.load(tmp_path / 'v.pt')
    assert np.allclose(again.value(data['x']), head.value(data['x']))
    torch.save({'format': 'other'}, tmp_path / 'bad.pt')
    with pytest.raises(CheckpointError, match='not a'):
        PodValueHead.load(tmp_path / 'bad.pt')
    # the forest policy ranks by it under the objective 'value'
    valued = build_pod_policies(['forest'], engine=engine, steps=1, samples=1,
                                objective=Objective(dlo='value'), value_head=again)
    stows_v, _, _ = run_pods(PodConfig(seed=5000, pods=1, bins=3, budget=2),
                             lambda: valued, progress=False)
    assert stows_v and all(np.isfinite(s.values).all() for s in stows_v)
    with pytest.raises(InvalidInputError, match='no value head'):
        run_pods(PodConfig(seed=5000, pods=1, bins=3, budget=1),
                 lambda: build_pod_policies(['forest'], engine=engine, steps=1, samples=1,
                                            objective=Objective(dlo='value')),
                 progress=False)
