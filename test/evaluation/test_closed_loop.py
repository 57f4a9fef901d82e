# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Closed-loop planning: every policy on 3 small bins, the bookkeeping behind its table, the
planner objective of the forest policies and the emptier-bin protocol."""

from collections import defaultdict
import json

import numpy as np
import pytest

from forest_model.checkpoints import default_dlo_path
from forest_model.cli import main
from forest_model.dlo import DloPredictor
from forest_model.evaluation import closed_loop
from forest_model.evaluation.closed_loop import (
    NOISE,
    ORACLE,
    POLICIES,
    ClosedLoopConfig,
    build_policies,
    run_bin,
    run_closed_loop,
)
from forest_model.evaluation.closed_loop_report import (
    BIN_METRICS,
    REFERENCES,
    closed_loop_metrics,
    plot_closed_loop,
    write_closed_loop_report,
)
from forest_model.evaluation.samples import finite_json
from forest_model.planning import Objective
from forest_model.sim.pymunk.catalogue import ItemSpec, sample_bin
from forest_model.sim.pymunk.engine import fill_bin
from forest_model.sim.pymunk.world import StowWorld
from forest_model.types import StowIntent

CFG = ClosedLoopConfig(seed=2000, bins=3, first_bin=1, budget=2, oracle_seeds=2)


@pytest.fixture(scope='module')
def run(engine):
    policies = build_policies(POLICIES, engine=engine, dlo=DloPredictor.load(default_dlo_path()),
                              steps=1, samples=1, node_steps=1, node_samples=1)
    return run_closed_loop(CFG, lambda: policies, progress=False, keep_snapshots=True)


def _rng(*entropy):
    return np.random.default_rng(np.random.SeedSequence(list(entropy)))


def test_every_policy_fills_every_bin_and_counts_each_item_once(run):
    records, summaries = run
    assert {(s['policy'], s['bin_index']) for s in summaries} == \
        {(p, b) for p in POLICIES for b in (1, 2, 3)}
    assert sum(s['stows'] for s in summaries) == len(records) > len(POLICIES)
    for s in summaries:
        mine = [r for r in records if (r.policy, r.bin_index) == (s['policy'], s['bin_index'])]
        assert [r.step for r in mine] == list(range(len(mine))) and len(mine) <= CFG.budget
        assert s['items'] == sum(r.success for r in mine)
        assert s['failed'] == len(mine) - s['items'] <= 1
        # The world holds the start items plus one more per executed stow, never counted twice.
        assert [r.items_before for r in mine] == [s['start_items'] + k for k in range(len(mine))]


def test_same_bins_items_and_noise_seeds_for_every_policy(run):
    records, _ = run
    by_step = defaultdict(list)
    for r in records:
        by_step[r.bin_index, r.step].append(r)
    for (b, step), group in by_step.items():
        assert len({r.item_hash for r in group}) == 1
        assert all(r.noise_entropy == [CFG.seed, b, step, NOISE] for r in group)
        if step == 0:
            assert len(group) == len(POLICIES)
            assert len({r.pre_hash for r in group}) == 1
            assert len({json.dumps(r.intents) for r in group}) == 1


def _oracle_means(r):
    spec = ItemSpec.from_dict(r.item)
    world = StowWorld.from_snapshot(r.snapshot, config=CFG.physics)
    means = []
    for vec in r.intents:
        scores = []
        for j in range(CFG.oracle_seeds):
            world.restore(r.snapshot)
            out, _ = world.execute(StowIntent.from_vector(vec), spec,
                                   _rng(CFG.seed, r.bin_index, r.step, ORACLE, j))
            scores.append(out.lo_after_m - out.lo_before_m if out.success
                          else -out.lo_before_m)
        means.append(np.mean(scores))
    return means


def test_oracle_picks_the_best_mean_on_its_own_seeds_and_stows_replay(run):
    records, _ = run
    oracle = [r for r in records if r.policy == 'oracle']
    assert oracle
    for r in oracle:
        means = _oracle_means(r)
        np.testing.assert_allclose(r.values, means, atol=1e-9)
        assert r.oracle_values == r.values and means[r.choice] == max(means)
    judged = [r for r in records if r.policy == 'forest']
    for r in judged:   # the other policies' picks are judged on the same oracle seeds
        np.testing.assert_allclose(r.oracle_values, _oracle_means(r), atol=1e-9)
    for r in records:   # every recorded stow replays from its snapshot with its noise seed
        world = StowWorld.from_snapshot(r.snapshot, config=CFG.physics)
        out, _ = world.execute(StowIntent.from_vector(r.intents[r.choice]),
                               ItemSpec.from_dict(r.item), _rng(*r.noise_entropy))
        assert (out.success, out.lo_after_m) == (r.success, pytest.approx(r.lo_after_m))


def test_metrics_json_shapes_and_report(run, tmp_path):
    records, summaries = run
    metrics = closed_loop_metrics(records, summaries, resamples=50)
    assert metrics['bins'] == 3 and list(metrics['policies']) == list(POLICIES)
    for entry in metrics['policies'].values():
        for key in (*BIN_METRICS, 'failure_rate', 'decision_ms_median'):
            e = entry[key]
            assert set(e) == {'mean', 'low', 'high'}
            if np.isfinite(e['low']):
                assert e['low'] - 1e-9 <= e['mean'] <= e['high'] + 1e-9
    share = metrics['oracle_gain_share']
    assert set(share) == set(POLICIES)
    for key in ('items_per_bin', 'dlo_per_stow_m'):
        if np.isfinite(share['oracle'][key]['mean']):
            assert share['oracle'][key]['mean'] == pytest.approx(1.0)
            assert share['random'][key]['mean'] == pytest.approx(0.0)
    for scope in ('first_stow', 'all_stows'):
        assert set(metrics[scope]) == set(POLICIES)
        assert metrics[scope]['oracle']['regret_m']['mean'] == 0.0
        assert all(e['regret_m']['mean'] >= 0 for e in metrics[scope].values())
    diff = metrics['paired_difference']
    assert set(diff) == set(REFERENCES)
    assert all(set(diff[ref]) == set(POLICIES) - {ref} for ref in REFERENCES)
    assert diff['heuristic']['random']['items_per_bin']['mean'] == pytest.approx(
        metrics['policies']['random']['items_per_bin']['mean']
        - metrics['policies']['heuristic']['items_per_bin']['mean'])
    metrics['protocol'] = {'command': 'test', **{k: v for k, v in CFG.__dict__.items()
                                                 if k != 'physics'}, 'forest': '1 x 1'}
    metrics['seconds'] = 0.0
    plot = plot_closed_loop(metrics, tmp_path / 'closed_loop.png')
    metrics['stows'] = [r.to_dict() for r in records]
    json.loads(json.dumps(finite_json(metrics)))
    report = write_closed_loop_report(tmp_path, metrics, [str(plot)]).read_text()
    assert plot.stat().st_size > 0 and 'oracle' in report and 'closed_loop.png' in report


def test_cli_writes_outputs_and_refuses_bad_input(tmp_path, capsys):
    assert main(['plan-eval', '--out', str(tmp_path), '--bins', '1', '--first-bin', '1',
                 '--budget', '1', '--steps', '1', '--samples', '1', '--no-progress']) == 0
    for name in ('report.md', 'metrics.json', 'closed_loop.png'):
        assert (tmp_path / name).is_file()
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert len(metrics['stows']) >= 6
    # the picture sequence of one bin, heuristic beside FOREST, linked from the report
    assert metrics['example_bin']['policies'] == ['heuristic', 'forest']
    picture = tmp_path / 'example_bin.png'
    assert picture.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and picture.stat().st_size > 5000
    assert 'example_bin.png' in (tmp_path / 'report.md').read_text()
    capsys.readouterr()
    assert main(['plan-eval', '--out', str(tmp_path), '--policies', 'forest,best']) == 1
    err = capsys.readouterr().err.strip()
    assert '\n' not in err and "--policies: unknown ['best']" in err
    for flag, bad in (('--sweep-cost', '-0.01'), ('--confidence-weight', 'inf'),
                      ('--fill-max', '0.01')):
        assert main(['plan-eval', '--out', str(tmp_path), '--policies', 'heuristic', flag,
                     bad]) == 1
        assert f'error: {flag}: ' in capsys.readouterr().err, flag


def test_forest_policies_choose_under_the_objective(engine, run):
    records, _ = run
    geometric = build_policies(['forest'], engine=engine, steps=1, samples=1,
                               objective=Objective(dlo='geometric'))['forest']
    no_sweeps = build_policies(['forest'], engine=engine, steps=1, samples=1,
                               objective=Objective(sweep_cost_m=1.0))['forest']
    picks = []
    for b in (1, 2, 3):
        mine, _ = run_bin(CFG, b, 'forest', geometric)   # = forest_geometric, pick for pick
        assert [r.choice for r in mine] == [r.choice for r in records
                                            if (r.policy, r.bin_index) == ('forest_geometric', b)]
        mine, _ = run_bin(CFG, b, 'forest', no_sweeps)
        picks += [(r.mode, r.direct_candidates) for r in mine]
    assert any(direct for _, direct in picks)
    assert all(mode == 'direct' for mode, direct in picks if direct)


def test_the_unseen_world_runs_with_its_own_cells_and_induct_camera(tmp_path):
    """--world unseen: the bins, items and cameras of the held-out family (its induct camera
    at 320 px/m described to FOREST); other bins than base's at the same seed."""
    out = {}
    for world in ('base', 'unseen'):
        path = tmp_path / world
        assert main(['plan-eval', '--out', str(path), '--seed', '2000', '--bins', '2',
                     '--first-bin', '1', '--budget', '2', '--policies', 'heuristic,forest',
                     '--steps', '1',
                     '--samples', '1', '--oracle-seeds', '1', '--world', world,
                     '--no-progress']) == 0
        out[world] = json.loads((path / 'metrics.json').read_text())
    assert out['unseen']['protocol']['family'] == 'unseen'
    widths = {w: [s['bin_width_m'] for s in m['bin_summaries']] for w, m in out.items()}
    assert widths['base'] != widths['unseen']
    assert any(r['policy'] == 'forest' for r in out['unseen']['stows'])


def _start_hash(b):
    """The bin's state before its first stow as the closed loop drew it before --fill-max."""
    rng = _rng(CFG.seed, b)
    world = StowWorld(sample_bin(rng), config=CFG.physics)
    fill_bin(world, rng)
    return closed_loop._hash(world.snapshot())


def test_fill_max_empties_the_same_bins_and_the_default_fill_is_the_generators(tmp_path):
    stows, bins = {}, (3, 4, 5)
    for fill in ('default', '0.25'):
        out = tmp_path / fill
        argv = ['plan-eval', '--out', str(out), '--seed', '2000', '--bins', '3',
                '--first-bin', '3', '--policies', 'heuristic', '--oracle-seeds', '1',
                '--no-progress']
        assert main(argv + ([] if fill == 'default' else ['--fill-max', fill])) == 0
        metrics = json.loads((out / 'metrics.json').read_text())
        summaries = metrics['bin_summaries']
        assert [s['bin_index'] for s in summaries] == list(bins)
        assert [s['bin_width_m'] for s in summaries] == \
            [sample_bin(_rng(CFG.seed, b)).width_m for b in bins]     # the same bins
        stows[fill] = [s['stows'] for s in summaries]
        first = [r for r in metrics['stows'] if r['step'] == 0]
        report = (out / 'report.md').read_text()
        if fill == 'default':   # the default pre-fill is the generator's, item for item
            assert metrics['protocol']['fill_max'] is None        # the world's own: 0.65
            assert first and all(r['pre_hash'] == _start_hash(r['bin_index']) for r in first)
            assert 'the bins and fills of `forest sim --seed 2000 --world base`' in report
        else:
            assert metrics['protocol']['fill_max'] == 0.25
            assert 'pre-filled to 5-25% of the width' in report
    # bins 3..5 of seed 2000: as many stows in every bin, more in total (0, 0, 2 -> 3, 0, 2)
    assert all(e >= d for e, d in zip(stows['0.25'], stows['default']))
    assert sum(stows['0.25']) > sum(stows['default'])
