# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A tiny VAE + world model overfits a handful of events; a zero residual predicts the prior."""

import numpy as np
import pytest
import torch

from forest_model.evaluation.baselines import copy_paste_gravity
from forest_model.evaluation.metrics import n_iou, o_iou
from forest_model.train.data import encode_stows, slot_masks
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import evaluate_world, train_world
from forest_model.types import StowIntent
from forest_model.world.diffusion import DiffusionSchedule
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.prior import new_item_prior

from .train_fixtures import make_samples


@pytest.fixture(scope='module')
def trained_vae(tiny_config):
    """The tiny VAE trained on four samples (shared: it is the slow part)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    config = tiny_config
    samples = make_samples(4)
    masks = slot_masks(samples)
    res = train_vae(masks, masks, config, iters=400, batch_size=16, lr=1e-2, progress=False)
    torch.set_num_threads(before)
    return config, samples, res


class ZeroResidualDiT(ForestDiT):
    """Predicts the exact epsilon of x_0 = 0: x_t / sqrt(1 - abar_t), slot by slot."""

    def forward(self, x_t, t, ctx, mods=None):
        schedule = DiffusionSchedule(self.config.diffusion_steps, self.config.schedule)
        per_stow = torch.tensor([q // self.config.tokens_per_slot for q in ctx.layout.q_lens])
        t_slot = t.repeat_interleave(per_stow)                             # (sum S,)
        noise_std = schedule._gather(np.sqrt(1.0 - schedule.alphas_cumprod), t_slot, x_t)
        return x_t / noise_std


@pytest.mark.parametrize('residual,prediction,weighting', [
    (False, 'epsilon', 'uniform'),
    (True, 'epsilon', 'uniform'),
    (True, 'v', 'x0'),
    (True, 'v', 'min_snr'),
    (False, 'v', 'x0'),
])
def test_tiny_model_overfits(trained_vae, residual, prediction, weighting):
    config, samples, vae_res = trained_vae
    config = config.with_(residual_prior=residual, prediction=prediction,
                          loss_weighting=weighting,
                          min_snr_gamma=5.0 if weighting == 'min_snr' else 0.0)
    assert vae_res.iou > 0.9
    stows = encode_stows(vae_res.vae, samples)
    res = train_world(stows, [], config, vae_res.vae, iters=500, batch_size=4, lr=3e-3,
                      eval_every=0, progress=False, ema_decay=0.9)
    assert res.loss_history[-1][1] < 0.1 * res.loss_history[0][1]
    niou, oiou = evaluate_world(WorldModel(config, res.ema, vae_res.vae), samples, steps=20)
    assert niou > 0.8 and oiou > 0.75, (niou, oiou)


@pytest.mark.parametrize('sampler', ['ddim', 'ddpm'])
def test_zero_residual_predicts_the_prior(trained_vae, sampler):
    """residual_prior: a model with nothing to add returns old items unchanged and the new
    item at its copy-paste+gravity placement, up to the VAE's reconstruction."""
    config, samples, vae_res = trained_vae
    assert config.residual_prior
    vae = vae_res.vae.eval()
    model = WorldModel(config, ZeroResidualDiT(config), vae, sampler=sampler)
    plain = WorldModel(config.with_(prior_decode=False), model.dit, vae, sampler=sampler)
    ious = []
    for s in samples:
        intent = StowIntent.from_vector(s.intent)
        pred, decoded = (m.predict(s.pre_slots, s.pre_rgb, s.item, s.props, [intent], steps=10,
                                   seed=1)[0] for m in (model, plain))
        prior = np.concatenate([new_item_prior(s.pre_slots, s.item, s.intent)[None],
                                s.pre_slots[1:]]).astype(np.float32)     # (S, R, R)
        with torch.no_grad():
            recon = torch.sigmoid(vae.decode(vae.encode(torch.from_numpy(prior)))).numpy()
        # prior-corrected decoding: the prior masks themselves; plain: the decoded prior
        np.testing.assert_array_equal(pred.prob, prior)
        np.testing.assert_allclose(decoded.prob, recon, atol=1e-4)
        target = copy_paste_gravity(s.pre_slots, s.item, s.intent)
        ious.append((n_iou(decoded.slots, target), o_iou(decoded.slots, target)))
        assert n_iou(pred.slots, target) == 1.0      # the new item's slot wins its overlaps
    n, o = np.array(ious).T
    # up to the 16 x 16 tiny VAE (mask IoU > 0.9), which may lose a row of a thin mask
    assert n.mean() > 0.85 and o.mean() > 0.85 and min(n.min(), o.min()) > 0.75, ious
