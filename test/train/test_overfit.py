# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A tiny VAE + world model overfits a handful of events; a zero residual predicts the prior."""

import numpy as np
import pytest
import torch

from forest_model.geometry import copy_paste_gravity, n_iou, o_iou
from forest_model.train.data import encode_samples, slot_masks
from forest_model.train.recipes import Recipe, VAERecipe, WorldRecipe
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import DenoiseLoss, evaluate_world, train_world
from forest_model.types import StowIntent
from forest_model.world.batch import collate
from forest_model.world.decode import resolve_labels
from forest_model.world.diffusion import DiffusionSchedule
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.prior import new_item_prior
from forest_model.world.sampling import SamplingConfig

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
    res = train_vae(masks, masks, config.vae, VAERecipe(iters=1000, batch_size=16, lr=3e-3),
                    seed=test_seed, progress=False)
    torch.set_num_threads(before)
    return config, samples, res


def test_tiny_vae_reconstructs_its_training_masks(trained_vae):
    assert trained_vae[2].iou > 0.9               # measured 0.96-1.0 (3 seeds x 3 kernel sets)


def _fixed_loss(dit: ForestDiT, config, stows) -> float:
    """The training loss of dit on every stow at fixed timesteps and noise (no sampling luck):
    the mean over t in {5, 25, 50, 75, 95} % of T, four noise draws each."""
    loss_fn = DenoiseLoss(dit, DiffusionSchedule(config.diffusion_steps))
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
        schedule = DiffusionSchedule(self.config.diffusion_steps)
        per_stow = torch.tensor([q // self.config.tokens_per_slot for q in ctx.layout.q_lens])
        t_slot = t.repeat_interleave(per_stow)                             # (sum S,)
        noise_std = schedule._gather(np.sqrt(1.0 - schedule.alphas_cumprod), t_slot, x_t)
        return x_t / noise_std


def _train(trained_vae, test_seed, iters: int, lr: float, precision: str = 'fp32',
           **changes):
    config, samples, vae_res = trained_vae
    config = config.with_(**changes)
    stows = encode_samples(vae_res.vae, samples)
    recipe = Recipe('tiny', config, world=WorldRecipe(iters=iters, batch_size=4, lr=lr,
                                                      eval_every=0, ema_decay=0.9))
    res = train_world(stows, [], recipe, vae_res.vae, seed=test_seed, progress=False,
                      precision=precision)
    return config, stows, res


@pytest.mark.parametrize('residual,prediction,priors', [
    (False, 'epsilon', True), (True, 'epsilon', True), (True, 'v', True), (False, 'v', True),
    (False, 'epsilon', False)])                 # the last: the paper's architecture as written
def test_tiny_model_fits_its_training_stows(trained_vae, test_seed, residual, prediction,
                                            priors):
    """Every objective learns: 500 steps cut its own loss on its four training stows (fixed
    timesteps and noise) to a small fraction of the same initial model's, in the same run.
    Measured 0.003-0.096 over 3 seeds x 2 kernel sets; the bound leaves a 2x margin."""
    config, stows, res = _train(trained_vae, test_seed, 500, 3e-3, residual_prior=residual,
                                prediction=prediction, slot_prior=priors, intent_map=priors)
    torch.manual_seed(test_seed)                              # train_world's initial model
    initial = _fixed_loss(ForestDiT(config), config, stows)
    assert _fixed_loss(res.ema, config, stows) < 0.2 * initial


def test_bf16_autocast_trains_as_fp32_does(trained_vae, test_seed):
    """Under bf16 autocast (emulated on a CPU without bf16 units) the cpu preset's objective
    learns as in fp32: the same bound as above on its own fixed-noise loss, the weights stay
    float32, and the loss falls within a factor 3 of fp32's after the same steps (same run)."""
    kw = dict(residual_prior=True, prediction='v')
    config, stows, bf16 = _train(trained_vae, test_seed, 300, 3e-3, precision='bf16', **kw)
    _, _, fp32 = _train(trained_vae, test_seed, 300, 3e-3, precision='fp32', **kw)
    assert all(p.dtype == torch.float32 for p in bf16.ema.parameters())
    torch.manual_seed(test_seed)
    initial = _fixed_loss(ForestDiT(config), config, stows)
    lb, lf = _fixed_loss(bf16.ema, config, stows), _fixed_loss(fp32.ema, config, stows)
    assert lb < 0.3 * initial and lb < 3 * lf, (lb, lf, initial)


def _vae_ceiling(vae, samples) -> tuple[float, float]:
    """N-IoU and O-IoU of the VAE's own reconstruction of the true post slots: what a world
    model that samples the exact post latents would score (the VAE caps every prediction)."""
    n, o = [], []
    with torch.no_grad():
        for s in samples:
            post = torch.from_numpy(s.post_slots.astype(np.float32))
            labels = resolve_labels(torch.sigmoid(vae.decode(vae.encode(post)))).numpy()
            slots = labels[None] == np.arange(1, len(post) + 1)[:, None, None]
            n.append(n_iou(slots, s.post_slots))
            o.append(o_iou(slots, s.post_slots))
    return float(np.mean(n)), float(np.nanmean(o))


@pytest.mark.parametrize('objective', [
    {'prediction': 'v', 'residual_prior': True},                 # the cpu preset's
    {'prediction': 'epsilon', 'residual_prior': False},          # the paper's as written
])
def test_tiny_model_reproduces_its_training_stows(trained_vae, test_seed, objective):
    """Trained gently to convergence, the sampler draws the training stows' post states back
    nearly as well as the VAE itself can represent them (computed in the same run): a weak
    fixture VAE caps N-IoU (0.867 at one seed and kernel set), not the world model. Mean
    over three sampling seeds; measured gaps to that ceiling at most 0.025 (N) and 0.06 (O)
    over 3 seeds x 3 kernel sets (docs/experiments/2026-12-15-portable-tests.md)."""
    config, stows, res = _train(trained_vae, test_seed, 1000, 1e-3, **objective)
    samples, vae = trained_vae[1], trained_vae[2].vae
    model = WorldModel(config, res.ema, vae)
    scores = [evaluate_world(model, samples, SamplingConfig(steps=20, seed=test_seed + k))
              for k in range(3)]
    niou, oiou = np.mean(scores, axis=0)
    ceiling_n, ceiling_o = _vae_ceiling(vae, samples)
    assert niou > ceiling_n - 0.1 and oiou > ceiling_o - 0.15, (niou, oiou, ceiling_n, ceiling_o)
    assert niou > 0.7 and oiou > 0.7, (niou, oiou)         # and the fixture is not degenerate


def test_zero_residual_predicts_the_prior(trained_vae):
    """residual_prior: a model with nothing to add returns old items unchanged and the new
    item at its copy-paste+gravity placement, up to the VAE's reconstruction."""
    config, samples, vae_res = trained_vae
    assert config.residual_prior
    vae = vae_res.vae.eval()
    sampling = SamplingConfig(steps=10, seed=1)
    model = WorldModel(config, ZeroResidualDiT(config), vae,
                       sampling=sampling.with_(prior_decode=True))
    plain = WorldModel(config, model.dit, vae, sampling=sampling)
    for s in samples:
        intent = StowIntent.from_vector(s.intent)
        pred, decoded = (m.predict(s.pre_slots, s.pre_rgb, s.item, s.props, [intent])[0]
                         for m in (model, plain))
        prior = np.concatenate([new_item_prior(s.pre_slots, s.item, s.intent)[None],
                                s.pre_slots[1:]]).astype(np.float32)     # (S, R, R)
        with torch.no_grad():
            recon = torch.sigmoid(vae.decode(vae.encode(torch.from_numpy(prior))))
        # prior-corrected decoding: the prior masks themselves (a copy, bit for bit)
        np.testing.assert_array_equal(pred.prob, prior)  # exact: residual 0, so z is z_prior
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
