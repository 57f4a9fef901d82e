# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""forest paper-tables: the paired bootstrap, DI + SI routing, the tables and claims end to end
with real (tiny, untrained) world models of each variant."""

import json

import numpy as np
import pytest
import torch

from forest_model.errors import InvalidInputError
from forest_model.evaluation import paper_tables, paper_tables_report
from forest_model.evaluation.metrics import paired_bootstrap
from forest_model.evaluation.predictors import baseline_predictors
from forest_model.world.config import WorldConfig
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import MaskVAE

from .scenes import make_chain


def test_paired_bootstrap_resamples_whole_groups():
    a = np.array([1.0, 1.0, 3.0, 3.0])
    b = np.zeros(4)
    # a constant difference has no spread however it is resampled
    const = paired_bootstrap(np.full(5, 2.0), np.ones(5), list('aabbc'), resamples=200)
    assert const['mean'] == pytest.approx(1.0)
    assert const['lo'] == pytest.approx(1.0) and const['hi'] == pytest.approx(1.0)
    # two groups of two stows: every resample is all-group-1 (1), all-group-2 (3) or mixed (2)
    got = paired_bootstrap(a, b, ['x', 'x', 'y', 'y'], resamples=500, seed=1)
    assert got['groups'] == 2 and got['mean'] == pytest.approx(2.0)
    assert got['lo'] == pytest.approx(1.0) and got['hi'] == pytest.approx(3.0)
    with pytest.raises(InvalidInputError, match='paired_bootstrap'):
        paired_bootstrap(a, b, ['x'])


def test_di_si_routes_each_mode_to_its_own_model():
    rng = np.random.default_rng(0)
    samples = make_chain(rng, length=3, bin_id='a') + make_chain(rng, length=3, bin_id='b',
                                                                  mode=1)
    base = baseline_predictors()
    seen = {0: [], 1: []}

    def spy(mode, predict):
        def wrapped(reqs):
            seen[mode] += [s.mode for _, _, s in reqs]
            return predict(reqs)
        return wrapped

    routed = paper_tables._route_by_mode(spy(0, base['copy_paste']), spy(1, base['cp_gravity']))
    reqs = [(s.pre_slots, s.pre_rgb, s) for s in samples[::-1]]  # modes interleaved order
    got = routed(reqs)
    assert seen[0] == [0, 0, 0] and seen[1] == [1, 1, 1]
    for (_, _, s), pred in zip(reqs, got):
        want = (base['copy_paste'] if s.mode == 0 else base['cp_gravity'])(
            [(s.pre_slots, s.pre_rgb, s)])[0]
        assert np.array_equal(pred, want)


def _tiny(variant='J', **changes):
    cfg = WorldConfig(resolution=32, vae_widths=(4, 8, 8), patch=2, rgb_patch=16, width=32,
                      depth=1, heads=2, diffusion_steps=50, variant=variant, **changes)
    model = WorldModel(cfg, ForestDiT(cfg), MaskVAE(cfg.vae))
    model.sampling = SamplingConfig(steps=2, samples=2)
    return model


def test_tables_and_claims_end_to_end(tmp_path, monkeypatch):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    samples = []
    for k in range(3):  # the longest chains (drawn in the figures) sort last
        samples += make_chain(rng, length=2, n0=1, bin_id=f'd{k}')
        samples += make_chain(rng, length=3, n0=2, bin_id=f's{k}', mode=1)
    models = {paper_tables.SHIPPED: _tiny(), 'J': _tiny(), 'DI': _tiny('DI'), 'SI': _tiny('SI'),
              'J-noRGB': _tiny(use_rgb=False), 'paper-arch': _tiny(
                  slot_prior=False, residual_prior=False, intent_map=False)}
    # the paper protocol's 50 steps are the schedule's; 2 keep the test quick
    monkeypatch.setattr(paper_tables, 'PAPER_SAMPLING', SamplingConfig(steps=2))
    out = paper_tables.compute(samples, models, resamples=100, progress=False)
    assert out['events'] == len(samples)
    for p in ('paper', 'product'):
        for name in ('J-shipped', 'J', 'DI+SI', 'J-noRGB', 'paper-arch'):
            assert f'{name}@{p}' in out['methods']
        assert f'DI@{p}' not in out['methods'] and f'J-noProp@{p}' not in out['methods']
        verdicts = {r['claim']: r['verdict'] for r in out['claims'][p]}
        assert set(verdicts.values()) <= {'reproduced', 'not reproduced', 'opposite',
                                          'not measured'}
        # variants not given are not measured; given ones are
        assert verdicts['without the property token, direct-insert N-IoU drops'] == \
            'not measured'
        assert verdicts['without RGB, direct-insert N-IoU drops'] != 'not measured'
        assert verdicts["(ours, not the paper's) without RGB, sweep-insert N-IoU drops"] != \
            'not measured'
        for r in out['claims'][p]:
            if r['difference'] is not None:
                assert r['difference']['lo'] <= r['difference']['mean'] + 1e-9
                assert r['difference']['mean'] <= r['difference']['hi'] + 1e-9
    # multi-stow: counts per step over the 6 chains, first step shared by every mode
    rows = out['multistow']
    assert [r['count'] for r in rows] == [6, 6, 3]
    first = rows[0]['J-shipped@paper']
    assert first['teacher'] == pytest.approx(first['rollout'])
    files = paper_tables_report.write(tmp_path, out, {'paper': 'p', 'product': 'q'}, 'forest x')
    names = {f.rsplit('/', 1)[-1] for f in files}
    assert {'README.md', 'metrics.json', 'cp_niou_hist.png', 'item_size_hist.png',
            'multistep_paper.png', 'multistep_product.png'} <= names
    text = (tmp_path / 'README.md').read_text()
    assert 'Table 1' in text and 'Ablation' in text and 'Multi-stow' in text
    assert 'paper DI / SI' in text and '0.702' in text  # the paper's numbers beside ours
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert metrics['command'] == 'forest x' and metrics['dlo'] is None
