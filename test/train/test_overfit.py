# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A tiny VAE + world model overfits a handful of events; a zero residual predicts the prior."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from forest_model.evaluation.baselines import copy_paste_gravity
from forest_model.evaluation.metrics import n_iou, o_iou
from forest_model.train.data import encode_stows, slot_masks
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import DenoiseLoss, evaluate_world, train_world
from forest_model.types import StowIntent
from forest_model.world.batch import collate
from forest_model.world.diffusion import DiffusionSchedule
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.prior import new_item_prior
from forest_model.world.vae import dice_loss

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


@pytest.mark.parametrize('residual,prediction,weighting,mask_loss,geometry', [
    (False, 'epsilon', 'uniform', 0.0, False),
    (True, 'epsilon', 'uniform', 0.0, False),
    (True, 'v', 'x0', 0.0, False),
    (True, 'v', 'min_snr', 0.0, False),
    (False, 'v', 'x0', 0.0, False),
    (True, 'v', 'uniform', 0.2, False),
    (True, 'v', 'uniform', 0.0, True),
])
def test_tiny_model_overfits(trained_vae, residual, prediction, weighting, mask_loss, geometry):
    config, samples, vae_res = trained_vae
    config = config.with_(residual_prior=residual, prediction=prediction,
                          loss_weighting=weighting, mask_loss=mask_loss, geometry_map=geometry,
                          min_snr_gamma=5.0 if weighting == 'min_snr' else 0.0)
    assert vae_res.iou > 0.9
    stows = encode_stows(vae_res.vae, samples, geometry=geometry)
    res = train_world(stows, [], config, vae_res.vae, iters=500, batch_size=4, lr=3e-3,
                      eval_every=0, progress=False, ema_decay=0.9)
    assert res.loss_history[-1][1] < 0.1 * res.loss_history[0][1]
    niou, oiou = evaluate_world(WorldModel(config, res.ema, vae_res.vae), samples, steps=20)
    assert niou > 0.8 and oiou > 0.75, (niou, oiou)


@pytest.mark.parametrize('prediction', ['v', 'epsilon'])
def test_mask_loss_scores_the_decoded_x0_estimate(trained_vae, prediction):
    """config.mask_loss: BCE + Dice of the VAE decoding of the new item's x_0 estimate,
    on the stows at t >= mask_loss_t_min * T only; gradients reach the DiT, not the VAE."""
    config, samples, vae_res = trained_vae
    config = config.with_(prediction=prediction, mask_loss=1.0, mask_loss_t_min=0.5)
    vae = vae_res.vae.eval().requires_grad_(False)
    stows = encode_stows(vae, samples)
    assert all(s.post_mask0.shape == s_.post_slots[0].shape for s, s_ in zip(stows, samples))
    batch = collate(stows, max_slots=config.max_slots, generator=torch.Generator().manual_seed(0))
    schedule = DiffusionSchedule(config.diffusion_steps, config.schedule)
    big_t = config.diffusion_steps
    t = torch.tensor([big_t // 10, 7 * big_t // 10, 9 * big_t // 10, big_t - 1])
    noise = torch.randn(batch.post.shape, generator=torch.Generator().manual_seed(1))
    counts = torch.tensor(batch.n_slots)
    x0 = batch.post - batch.slot_prior()
    t_slot = t.repeat_interleave(counts)
    x_t = schedule.add_noise(x0, noise, t_slot)
    exact = schedule.target(x0, noise, t_slot, prediction)
    dit = ForestDiT(config)
    loss_fn = DenoiseLoss(dit, schedule, vae=vae)
    first = (torch.cumsum(counts, 0) - counts)[1:]                 # the stows at t >= 500
    logits = vae.decode(batch.post[first])
    target = batch.post_mask0[1:].float()
    expected = (F.binary_cross_entropy_with_logits(logits, target)
                + dice_loss(logits, target)) * 0.75
    got = loss_fn.mask_loss(batch, t, x_t, exact, counts)
    torch.testing.assert_close(got, expected, atol=1e-3, rtol=1e-3)
    assert float(loss_fn.mask_loss(batch, t, x_t, torch.zeros_like(exact), counts)) > float(got)
    clean = torch.full((4,), big_t // 10)                          # every stow below t_min
    assert float(loss_fn.mask_loss(batch, clean, x_t, exact, counts)) == 0.0
    vae.zero_grad(set_to_none=True)              # (the fixture's own training left grads)
    loss_fn(batch, t, noise).backward()
    assert all(p.grad is None for p in vae.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in dit.parameters())
    with pytest.raises(ValueError, match='mask_loss'):
        DenoiseLoss(dit, schedule).mask_loss(batch, t, x_t, exact, counts)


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


def test_geometry_masks_are_the_same_in_training_and_inference(trained_vae):
    """LatentStow.geometry (config.geometry_map): the union of the pre-existing items and the
    new item's prior placement, from the training encoder and from WorldModel.encode."""
    config, samples, vae_res = trained_vae
    config = config.with_(geometry_map=True)
    model = WorldModel(config, ForestDiT(config), vae_res.vae)
    assert all(s.geometry is None for s in encode_stows(vae_res.vae, samples))
    for stow, s in zip(encode_stows(vae_res.vae, samples, geometry=True), samples):
        assert stow.geometry.shape == (2, config.resolution, config.resolution)
        assert np.array_equal(stow.geometry[0], s.pre_slots[1:].any(axis=0))
        assert np.array_equal(stow.geometry[1], new_item_prior(s.pre_slots, s.item, s.intent))
        served = model.encode(s.pre_slots, s.pre_rgb, s.item, s.props,
                              [StowIntent.from_vector(s.intent)])[0]
        assert np.array_equal(served.geometry, stow.geometry)
