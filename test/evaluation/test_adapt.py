# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest adapt`: recordings -> split by bin -> the adapt recipe from the shipped model ->
the comparison on held-out bins and the verdict, end to end on a small simulated recording."""

import json

import pytest

from forest_model.checkpoints import default_world_model_path
from forest_model.cli import main
from forest_model.errors import InvalidInputError
from forest_model.evaluation.adapt import decide, scaled_steps, split_bins
from forest_model.online.engine import ForesightEngine
from forest_model.stage1.cache import SampleCache


def test_split_keeps_bins_whole_and_holds_out_about_the_fraction():
    bins = [f'b{i // 3}' for i in range(30)]              # 10 bins of 3 stows
    split = split_bins(bins, 0.2, seed=1)
    assert len(split.test) == 6 and len(split.train) == 24
    assert not {bins[i] for i in split.test} & {bins[i] for i in split.train}
    assert split_bins(bins, 0.2, seed=1) == split        # seeded
    with pytest.raises(InvalidInputError, match='at least two bins'):
        split_bins(['one'] * 5, 0.2, seed=0)
    with pytest.raises(InvalidInputError, match='test-fraction'):
        split_bins(bins, 1.0, seed=0)


def test_steps_scale_with_the_data_within_the_recipe():
    assert scaled_steps(1500, 64, 1000) == 1500          # capped at the recipe's
    assert scaled_steps(1500, 64, 300) == 469            # 100 passes over 300 stows
    assert scaled_steps(1500, 64, 10) == 50              # at least 50


def _comparison(mean, lo, direct, sweep):
    d = {'mean': mean, 'lo': lo, 'hi': mean + 0.05, 'groups': 9}
    return {'modes': {'all': {'count': 40, 'difference': {'adapted - start': d}},
                      'direct_insert': {'difference': {'adapted - start': {'mean': direct}}},
                      'sweep_insert': {'difference': {'adapted - start': {'mean': sweep}}}}}


def test_the_verdict_switches_only_on_a_shown_gain_in_no_mode_worse():
    assert decide(_comparison(0.05, 0.01, 0.04, 0.06), kept_start=False)[0] == 'switch'
    assert decide(_comparison(0.05, -0.01, 0.04, 0.06), kept_start=False)[0] == 'keep'
    verdict, why = decide(_comparison(0.05, 0.01, 0.12, -0.01), kept_start=False)
    assert verdict == 'keep' and 'sweep_insert' in why
    assert decide(_comparison(0.05, 0.01, 0.04, 0.06), kept_start=True)[0] == 'keep'


def test_forest_adapt_end_to_end(tmp_path, capsys):
    bag, out = tmp_path / 'cell', tmp_path / 'adapted'
    assert main(['sim', '--events', '40', '--seed', '11', '--height', '64', '--out', str(bag),
                 '--no-progress']) == 0
    assert main(['adapt', str(bag), '--out', str(out), '--stages', 'world', '--no-progress',
                 '--test-fraction', '0.25', '--world-arg=--iters', '--world-arg=2',
                 '--world-arg=--eval-every', '--world-arg=1', '--world-arg=--batch-size',
                 '--world-arg=4', '--world-arg=--threads', '--world-arg=1']) == 0
    result = json.loads((out / 'adapt.json').read_text())
    train, test = SampleCache(out / 'train_cache'), SampleCache(out / 'test_cache')
    assert result['train_stows'] == len(train) and result['test_stows'] == len(test)
    assert not {s.bin_id for s in train} & {s.bin_id for s in test}   # bins never split
    modes = result['comparison']['modes']
    assert modes['all']['count'] == sum(modes[m]['count'] for m in modes if m != 'all')
    assert set(modes['all']['n_iou']) == {'start', 'adapted', 'cp_gravity'}
    assert result['verdict'] in ('switch', 'keep') and result['why']
    if result['kept_step'] == 0:        # the start kept: the adapted file is the start model
        assert result['verdict'] == 'keep'
        assert modes['all']['n_iou']['adapted'] == pytest.approx(modes['all']['n_iou']['start'])
    report = (out / 'report.md').read_text()
    assert f'**Verdict: {result["verdict"]}**' in report and 'adapted - start' in report
    engine = ForesightEngine.load(out / 'world.pt')              # what the node loads
    assert engine.model.resolution == 64
    ForesightEngine.load(out / 'world_adapted.pt')                # what training made
    served = (out / 'world.pt').read_bytes()
    start = default_world_model_path().read_bytes()
    assert (served == start) == (result['verdict'] == 'keep')    # keep: the start, as it was
    capsys.readouterr()
    assert main(['adapt', str(bag), '--out', str(out), '--stages', 'dlo']) != 0
    assert '--stages: some of placement, world, dlo with world' in capsys.readouterr().err
