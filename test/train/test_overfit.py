# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A tiny VAE + world model overfits a handful of events to a high N-IoU and O-IoU."""

import torch

from forest_model.train.data import encode_stows, slot_masks
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import evaluate_world, train_world
from forest_model.world.model import WorldModel

from .train_fixtures import make_samples


def test_tiny_model_overfits(tiny_config):
    torch.manual_seed(0)
    samples = make_samples(4)
    masks = slot_masks(samples)
    vae_res = train_vae(masks, masks, tiny_config, iters=400, batch_size=16, lr=1e-2,
                        progress=False)
    assert vae_res.iou > 0.9
    stows = encode_stows(vae_res.vae, samples)
    res = train_world(stows, [], tiny_config, vae_res.vae, iters=500, batch_size=4, lr=3e-3,
                      eval_every=0, progress=False, ema_decay=0.9)
    assert res.loss_history[-1][1] < 0.1 * res.loss_history[0][1]
    niou, oiou = evaluate_world(WorldModel(tiny_config, res.ema, vae_res.vae), samples,
                                steps=20)
    assert niou > 0.8 and oiou > 0.75, (niou, oiou)
