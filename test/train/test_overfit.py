# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A tiny VAE + world model overfits a handful of events; a zero residual predicts the prior."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from forest_model.geometry import copy_paste_gravity, n_iou
from forest_model.train.data import encode_stows, slot_masks
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import DenoiseLoss, evaluate_world, train_world
from forest_model.types import StowIntent
from forest_model.world.batch import collate
from forest_model.world.decode import resolve_labels
from forest_model.world.diffusion import DiffusionSchedule
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.prior import new_item_prior
from forest_model.world.vae import dice_loss

from .train_fixtures import make_samples


@pytest.fixture(scope='module')
def trained_vae(tiny_config, test_seed):
    """The tiny VAE trained on four samples (shared: it is the slow part).

    Trained gently (lr 3e-3, 1000 steps) so that it converges under any seed and kernel set:
    at lr 1e-2 and 400 steps its IoU ranged from 0.55 to 0.93 over three seeds.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    torch.manual_seed(test_seed)
    config = tiny_config
    samples = make_samples(4)
    masks = slot_masks(samples)
    res = train_vae(masks, masks, config, iters=1000, batch_size=16, lr=3e-3, seed=test_seed,
                    progress=False)
    torch.set_num_threads(before)
    return config, samples, res


def test_tiny_vae_reconstructs_its_training_masks(trained_vae):
    assert trained_vae[2].iou > 0.9               # measured 0.96-1.0 (3 seeds x 3 kernel sets)


def _fixed_loss(dit: ForestDiT, config, stows, vae) -> float:
    """The training loss of dit on every stow at fixed timesteps and noise (no sampling luck):
    the mean over t in {5, 25, 50, 75, 95} % of T, four noise draws each."""
    schedule = DiffusionSchedule(config.diffusion_steps, config.schedule)
    loss_fn = DenoiseLoss(dit, schedule, vae=vae if config.mask_loss > 0 else None)
    g = torch.Generator().manual_seed(123)
    values = []
    dit.eval()
    with torch.no_grad():
        for frac in (0.05, 0.25, 0.5, 0.75, 0.95):
            for _ in range(4):
                batch = collate(stows, max_slots=config.max_slots, generator=g)
                noise = torch.randn(batch.post.shape, generator=g)
                t = torch.full((batch.size,), int(frac * config.diffusion_steps))
                values.append(float(loss_fn(batch, t, noise)))
    return float(np.mean(values))


class ZeroResidualDiT(ForestDiT):
    """Predicts the exact epsilon of x_0 = 0: x_t / sqrt(1 - abar_t), slot by slot."""

    def forward(self, x_t, t, ctx, mods=None):
        schedule = DiffusionSchedule(self.config.diffusion_steps, self.config.schedule)
        per_stow = torch.tensor([q // self.config.tokens_per_slot for q in ctx.layout.q_lens])
        t_slot = t.repeat_interleave(per_stow)                             # (sum S,)
        noise_std = schedule._gather(np.sqrt(1.0 - schedule.alphas_cumprod), t_slot, x_t)
        return x_t / noise_std


#: N-IoU and O-IoU floors of a gently trained tiny model, by prediction target.
N_FLOOR = {'v': 0.9, 'epsilon': 0.85}
O_FLOOR = {'v': 0.9, 'epsilon': 0.8}


def _train(trained_vae, test_seed, iters: int, lr: float, **changes):
    config, samples, vae_res = trained_vae
    config = config.with_(**changes)
    stows = encode_stows(vae_res.vae, samples, geometry=config.geometry_map)
    res = train_world(stows, [], config, vae_res.vae, iters=iters, batch_size=4, lr=lr,
                      seed=test_seed, eval_every=0, progress=False, ema_decay=0.9)
    return config, stows, res


@pytest.mark.parametrize('residual,prediction,weighting,mask_loss,geometry', [
    (False, 'epsilon', 'uniform', 0.0, False),
    (True, 'epsilon', 'uniform', 0.0, False),
    (True, 'v', 'x0', 0.0, False),
    (True, 'v', 'min_snr', 0.0, False),
    (False, 'v', 'x0', 0.0, False),
    (True, 'v', 'uniform', 0.2, False),
    (True, 'v', 'uniform', 0.0, True),
])
def test_tiny_model_fits_its_training_stows(trained_vae, test_seed, residual, prediction,
                                            weighting, mask_loss, geometry):
    """Every objective learns: 500 steps cut its own loss on its four training stows (fixed
    timesteps and noise) to a small fraction of the same initial model's, in the same run.
    Measured 0.003-0.096 over 3 seeds x 2 kernel sets; the bound leaves a 2x margin."""
    config, stows, res = _train(trained_vae, test_seed, 500, 3e-3, residual_prior=residual,
                                prediction=prediction, loss_weighting=weighting,
                                mask_loss=mask_loss, geometry_map=geometry,
                                min_snr_gamma=5.0 if weighting == 'min_snr' else 0.0)
    vae = trained_vae[2].vae
    torch.manual_seed(test_seed)                              # train_world's initial model
    initial = _fixed_loss(ForestDiT(config), config, stows, vae)
    assert _fixed_loss(res.ema, config, stows, vae) < 0.2 * initial


@pytest.mark.parametrize('objective', [
    {'prediction': 'v', 'residual_prior': True},                 # the cpu preset's
    {'prediction': 'epsilon', 'residual_prior': False},          # the paper's as written
])
def test_tiny_model_reproduces_its_training_stows(trained_vae, test_seed, objective):
    """Trained gently to convergence, the sampler draws the training stows' post states back.
    The floors lie below the minimum over 3 seeds x 3 kernel sets by a margin
    (docs/experiments/2026-12-15-portable-tests.md)."""
    config, stows, res = _train(trained_vae, test_seed, 1000, 1e-3, **objective)
    samples, vae = trained_vae[1], trained_vae[2].vae
    niou, oiou = evaluate_world(WorldModel(config, res.ema, vae), samples, steps=20,
                                seed=test_seed)
    assert niou > N_FLOOR[objective['prediction']] and oiou > O_FLOOR[objective['prediction']], \
        (niou, oiou)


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
    # a wrong model output (the exact one pushed far off) decodes to wrong masks: with the
    # residual prior a merely small output would decode to the slot prior, which is close to
    # the truth on these stows, so only a clear error makes a clear margin
    wrong = exact + 3.0 * torch.randn(exact.shape, generator=torch.Generator().manual_seed(2))
    assert float(loss_fn.mask_loss(batch, t, x_t, wrong, counts)) > float(got) + 0.1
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
    for s in samples:
        intent = StowIntent.from_vector(s.intent)
        pred, decoded = (m.predict(s.pre_slots, s.pre_rgb, s.item, s.props, [intent], steps=10,
                                   seed=1)[0] for m in (model, plain))
        prior = np.concatenate([new_item_prior(s.pre_slots, s.item, s.intent)[None],
                                s.pre_slots[1:]]).astype(np.float32)     # (S, R, R)
        with torch.no_grad():
            recon = torch.sigmoid(vae.decode(vae.encode(torch.from_numpy(prior))))
        # prior-corrected decoding: the prior masks themselves (a copy, bit for bit)
        np.testing.assert_array_equal(pred.prob, prior)
        target = copy_paste_gravity(s.pre_slots, s.item, s.intent)
        assert n_iou(pred.slots, target) == 1.0      # the new item's slot wins its overlaps
        # plain decoding: the VAE's decoding of the prior latents. The sampler's x_0 is the
        # prior up to float32 rounding of (x_t - sqrt(1 - abar) eps) / sqrt(abar) over 10
        # steps; through the decoder that moves a probability by far less than 1e-4.
        np.testing.assert_allclose(decoded.prob, recon.numpy(), atol=1e-4)
        # and its masks are those of the reconstruction, whatever the VAE's quality; only a
        # pixel within that 1e-4 of the 0.5 threshold or of a tie between two slots may flip
        expected = resolve_labels(recon).numpy()
        top2 = recon.topk(2, dim=0).values.numpy()                     # (2, R, R)
        near = (np.abs(recon.numpy() - 0.5) < 1e-4).any(0) | (top2[0] - top2[1] < 2e-4)
        flipped = decoded.labels != expected
        assert not (flipped & ~near).any(), (s.stow_id, int(flipped.sum()), int(near.sum()))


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
