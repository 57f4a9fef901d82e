# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The FOREST column end to end with a real (tiny, untrained) world model."""

import numpy as np
import torch

from forest_model.evaluation.multistow import MODES, build_chains, run_multistow
from forest_model.evaluation.predictors import baseline_predictors, forest_predictor
from forest_model.evaluation.runner import score_events
from forest_model.world.config import WorldConfig
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import MaskVAE

from .scenes import make_chain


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
