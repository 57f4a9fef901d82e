# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The FOREST column end to end with a real (tiny, untrained) world model."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from forest_model.bag import iter_events
from forest_model.evaluation.multistow import MODES, build_chains, run_multistow
from forest_model.evaluation.predictors import baseline_predictors, forest_predictor
from forest_model.evaluation.runner import score_events
from forest_model.online.engine import ForesightEngine, StowQuery
from forest_model.planning import plan_inputs
from forest_model.sim import SimConfig, generate_events
from forest_model.sim.bullet.cell import INDUCT_PX_PER_M
from forest_model.stage1.build import Stage1Config, build_sample
from forest_model.stage1.sample import Sample
from forest_model.world.config import WorldConfig
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import MaskVAE

from .scenes import make_chain

SAMPLE_TEST = Path(__file__).resolve().parents[2] / 'bags' / 'sample_test'


def test_world_model_predictions_are_scored_and_rolled_out():
    cfg = WorldConfig(resolution=32, vae_widths=(4, 8, 8), patch=2, rgb_patch=16, width=32,
                      depth=1, heads=2, diffusion_steps=50)
    torch.manual_seed(0)
    model = WorldModel(cfg, ForestDiT(cfg), MaskVAE(cfg.vae))
    rng = np.random.default_rng(0)
    samples = make_chain(rng, r=32, length=3, n0=1, bin_id='a') + \
        make_chain(rng, r=32, length=2, n0=2, bin_id='b', mode=1)
    preds = {**baseline_predictors(), 'forest': forest_predictor(model, SamplingConfig(steps=2))}
    scored = score_events(samples, preds, progress=False)
    assert len(scored.preds['forest']) == len(samples)
    for s in samples:
        p = scored.preds['forest'][s.stow_id]
        assert p.shape == s.post_slots.shape and p.dtype == bool
    table = scored.table()
    assert set(table['direct_insert']['methods']) == {'copy_paste', 'cp_gravity', 'forest'}
    result = run_multistow(build_chains(samples, 2), {'forest': preds['forest']},
                           modes=MODES, teacher=scored.preds, progress=False)
    first = result['steps'][0]['forest']
    assert first['teacher'] == first['rollout'] == first['rollout_real_rgb']
    assert [r['count'] for r in result['steps']] == [2, 2, 1]


def test_a_product_prediction_reads_nothing_of_the_post_stow_state(engine):
    """The product protocol (the item read from the induct image, each stow predicted alone
    as foresight_node predicts it) gives the same masks when the post-stow image is noise
    and the post-stow masks and the item derived from them are garbage; the paper protocol,
    whose item is that post-stow mask, does change."""
    rng = np.random.default_rng(0)
    config = Stage1Config(resolution=engine.model.resolution)
    real, garbage = [], []
    for event in iter_events(SAMPLE_TEST):
        noisy = replace(event, post_rgb=rng.integers(0, 256, event.post_rgb.shape,
                                                     dtype=np.uint8))
        pair = build_sample(event, config), build_sample(noisy, config)
        if not all(isinstance(s, Sample) for s in pair) or \
                pair[0].n_slots > engine.model.max_slots:
            continue
        s, bad = pair
        real.append(s)
        garbage.append(replace(bad, post_slots=rng.random(bad.post_slots.shape) < 0.5,
                               item=rng.random(bad.item.shape) < 0.5, lo_after_m=-1.0))
        if len(real) == 4:
            break
    assert len(real) == 4, f'{SAMPLE_TEST}: too few usable stows'
    assert all(not np.array_equal(a.post_slots, b.post_slots) for a, b in zip(real, garbage))
    sampling = engine.model.sampling.with_(steps=4)
    product = forest_predictor(engine.model, sampling, item='induct', as_node=True)
    want = product([(s.pre_slots, s.pre_rgb, s) for s in real])
    got = product([(s.pre_slots, s.pre_rgb, s) for s in garbage])
    # the same computation on the same inputs, so exact equality
    for s, a, b in zip(real, want, got):
        assert np.array_equal(a, b), f'{s.stow_id}: the product prediction read the post state'
    paper = forest_predictor(engine.model, sampling, item='post', as_node=True)
    moved = [not np.array_equal(a, b) for a, b in zip(
        paper([(s.pre_slots, s.pre_rgb, s) for s in real]),
        paper([(s.pre_slots, s.pre_rgb, s) for s in garbage]))]
    assert any(moved), 'garbage post-stow masks did not reach the paper protocol either'


def test_the_node_the_evaluation_and_the_planner_read_one_item(engine):
    """A bullet stow with a side view and a catalogue record: foresight_node's engine
    (StowQuery -> prepare), stage 1's product item (what `forest eval --protocol product` and
    training with Recipe.item = 'induct' use) and the planner's proposal grid (plan_inputs,
    planner_node and plan-eval) read the same canonical item, from the side view."""
    r = engine.model.resolution
    config = Stage1Config(resolution=r, induct_px_per_m=INDUCT_PX_PER_M)
    node = ForesightEngine(engine.model, stage1=config)
    events = generate_events(8, 7400, config=SimConfig(height_px=64, engine='bullet',
                                                       family='randomized'), progress=False)
    checked = 0
    for e in events:
        sample = build_sample(e, config)
        if not isinstance(sample, Sample) or sample.n_slots > engine.model.max_slots:
            continue
        query = StowQuery(e.stow_id, e.pre_rgb, e.pre_labels, e.induct_rgb, e.props,
                          e.bin_width_m, e.bin_height_m, side_rgb=e.induct_side_rgb,
                          dimensions=e.dimensions)
        prepared = node.prepare(query)
        planned = plan_inputs(e.pre_rgb, e.pre_labels, e.induct_rgb,
                              induct_px_per_m=INDUCT_PX_PER_M, bin_width_m=e.bin_width_m,
                              bin_height_m=e.bin_height_m, positions=3, sweeps=1,
                              resolution=r, side_rgb=e.induct_side_rgb,
                              dimensions=e.dimensions)
        assert prepared.source == 'side'
        # one function (stage1.build.read_station) on the same inputs
        assert np.array_equal(prepared.item, sample.induct_item), e.stow_id  # exact: the same
        assert np.array_equal(planned.item, sample.induct_item), e.stow_id   # exact: the same
        checked += 1
    assert checked >= 4
