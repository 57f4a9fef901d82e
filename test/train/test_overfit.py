# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A tiny VAE + world model overfits a handful of events to a high N-IoU."""

import numpy as np
import torch

from forest_model.evaluation.metrics import n_iou, o_iou
from forest_model.train.data import encode_stows, slot_masks
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import evaluate_world, train_world
from forest_model.world.model import WorldModel

from .conftest import make_samples


def test_tiny_model_overfits(tiny_config):
    torch.manual_seed(0)
    samples = make_samples(4)
    masks = slot_masks(samples)
    vae_res = train_vae(masks, masks, tiny_config, iters=300, batch_size=32, lr=5e-3,
                        progress=False)
    assert vae_res.iou > 0.9
    stows = encode_stows(vae_res.vae, samples)
    res = train_world(stows, [], tiny_config, vae_res.vae, iters=400, batch_size=8, lr=2e-3,
                      eval_every=0, progress=False, ema_decay=0.95)
    model = WorldModel(tiny_config, res.ema, vae_res.vae)
    niou, oiou = evaluate_world(model, samples, steps=20)
    preds = model.predict_many([(s.pre_slots, s.pre_rgb, s.item, s.props,
                                 __import__('forest_model.types', fromlist=['StowIntent'])
                                 .StowIntent.from_vector(s.intent)) for s in samples],
                               steps=20)
    assert np.mean([n_iou(p.slots, s.post_slots) for p, s in zip(preds, samples)]) == niou
    assert np.nanmean([o_iou(p.slots, s.post_slots) for p, s in zip(preds, samples)]) == oiou
    print(f'vae IoU {vae_res.iou:.3f}, N-IoU {niou:.3f}, O-IoU {oiou:.3f}, '
          f'loss {res.loss_history[0][1]:.3f} -> {res.loss_history[-1][1]:.3f}')
    assert niou > 0.8 and oiou > 0.8
