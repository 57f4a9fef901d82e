# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What the samples of one candidate share is computed once: the result is the computation
that runs every sample as its own stow; bf16 autocast where asked, fp32 where the CPU lacks
it."""

import numpy as np
import pytest
import torch

from forest_model.dlo.encoders import PoolMaskEncoder
from forest_model.dlo.model import DloConfig, encode_candidates, encode_inputs
from forest_model.errors import InvalidInputError
from forest_model.world.batch import collate
from forest_model.world.decode import medoid_sample
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.precision import bf16_hardware, resolve_precision
from forest_model.world.vae import MaskVAE

from .test_model import INTENTS, SNAPPY, _inputs
from .world_fixtures import perturb

#: float32 rounding carried through a few DDIM steps of latents of order 1: the shared and
#: the per-sample runs compose the same products in other shapes (one query sequence per
#: candidate against its keys, or one per sample), so kernels may round differently.
CLOSE = {'atol': 1e-4, 'rtol': 1e-4}


@pytest.fixture
def model(tiny_config, test_seed):
    cfg = tiny_config.with_(max_slots=8)
    torch.manual_seed(test_seed)
    dit, vae = ForestDiT(cfg), MaskVAE(cfg.vae)
    perturb(dit, seed=test_seed, std=0.05)
    return WorldModel(cfg, dit, vae)


@pytest.mark.parametrize('attention', ['grouped', 'mask', 'loop'])
def test_sampling_with_a_shared_context_is_sampling_each_copy(model, attention):
    """repeats=n on K stows == the K*n copies packed as their own stows (same noise)."""
    model.attention = attention
    pre, rgb, item, props = _inputs()
    small = _inputs(1)
    stows = (model.encode(pre, rgb, item, props, INTENTS)
             + model.encode(small[0], rgb, item, props, INTENTS[:1]))
    n = 3
    shared = collate(stows, max_slots=model.max_slots)
    copies = collate([s for s in stows for _ in range(n)], max_slots=model.max_slots)
    assert copies.order == tuple(i * n + r for i in shared.order for r in range(n))
    z_shared = model.sample_latents(shared, torch.Generator().manual_seed(5), SNAPPY, n)
    z_copies = model.sample_latents(copies, torch.Generator().manual_seed(5), SNAPPY)
    torch.testing.assert_close(z_shared, z_copies, **CLOSE)
    p_shared = model.decode_batch(z_shared, shared, stows, True, n)
    p_copies = model.decode_batch(z_copies, copies, [s for s in stows for _ in range(n)], True)
    torch.testing.assert_close(p_shared, p_copies, **CLOSE)
    assert float((z_shared[:4] - z_shared[4:8]).abs().max()) > 0.01   # samples differ


def test_repeat_index_keeps_the_copies_of_a_stow_adjacent(model):
    pre, rgb, item, props = _inputs(2)
    batch = collate(model.encode(pre, rgb, item, props, INTENTS), max_slots=model.max_slots)
    assert batch.repeat_index(2).tolist() == [0, 1, 2, 0, 1, 2, 3, 4, 5, 3, 4, 5]
    assert batch.repeat_index(1).tolist() == list(range(6))


def test_keep_in_place_on_all_samples_at_once_is_per_sample(model):
    pre, rgb, item, props = _inputs()
    prior = pre.copy()
    prior[0] = item
    rng = np.random.default_rng(0)
    spread = np.array([0.05, 0.3, 0.6, 0.9, 1.2])[:, None, None, None]  # some snap, some not
    prob = torch.from_numpy(np.clip(prior[None].astype(np.float32) + spread * rng.normal(
        0, 1, (5, *prior.shape)), 0, 1)).float()
    together = prob.clone()
    WorldModel.keep_in_place(together, prior, 0.6, 0.5)
    for i in range(5):
        one = prob[i].clone()
        WorldModel.keep_in_place(one, prior, 0.6, 0.5)
        assert torch.equal(together[i], one)        # exact: the same elementwise ops
    snapped = (together == torch.from_numpy(prior).float()).flatten(2).all(-1)   # (5, S)
    assert snapped.any() and not snapped.all()


def test_medoid_counts_pixels_exactly():
    """IoUs from pixel counts: a sample equal to most others wins, ties go to the first."""
    a = torch.zeros(2, 16, 16, dtype=torch.bool)
    a[0, 2:6, 2:6] = True
    b = a.clone()
    b[0, 2:6, 2:7] = True
    assert medoid_sample(torch.stack([b, a, a, b, a])) == 1
    assert medoid_sample(torch.stack([a, b, a, b])) == 0


def test_dlo_candidates_share_their_pre_state_encoding():
    cfg = DloConfig(resolution=32, feature_dim=64, encoder='pool')
    enc = PoolMaskEncoder(32, grid=8)
    pre, rgb, _, _ = _inputs()
    posts = [np.roll(pre, k, axis=2) for k in (1, 3)]
    together = encode_candidates(enc, cfg, rgb, pre, posts)
    for post, got in zip(posts, together):
        alone = encode_inputs(enc, cfg, rgb, pre, post)
        for field in ('rgb', 'pre', 'post', 'pre_roles', 'post_roles'):
            np.testing.assert_allclose(getattr(got, field), getattr(alone, field), atol=1e-6)


def test_auto_precision_names_its_reason_and_is_fp32_without_bf16_units(monkeypatch):
    has, why = bf16_hardware('cpu')
    auto = resolve_precision('auto')
    assert auto.name == ('bf16' if has else 'fp32') and auto.reason == why
    assert auto.describe().startswith(f'{auto.name} (auto: ')
    monkeypatch.setenv('ONEDNN_MAX_CPU_ISA', 'AVX2')       # the kernel set caps oneDNN
    capped = resolve_precision('auto')
    assert capped.name == 'fp32' and ('caps it' in capped.reason or not has)
    assert resolve_precision('bf16').describe() == 'bf16 (forced)'
    with pytest.raises(InvalidInputError, match='precision: must be one of auto, fp32, bf16'):
        resolve_precision('fp16')


def test_forced_bf16_predicts_float32_outputs_near_fp32(model):
    """bf16 autocast runs on any CPU (emulated where it lacks the units); outputs reach numpy
    as float32, and the masks stay close to the fp32 ones on this small model."""
    pre, rgb, item, props = _inputs()
    fp32 = model.predict(pre, rgb, item, props, INTENTS, sampling=SNAPPY)
    model.precision = resolve_precision('bf16')
    bf16 = model.predict(pre, rgb, item, props, INTENTS, sampling=SNAPPY)
    for a, b in zip(fp32, bf16):
        assert b.prob.dtype == np.float32 and b.slots.dtype == bool
        assert np.isfinite(b.prob).all() and 0.0 <= b.confidence <= 1.0
        # bf16 keeps 8 bits of mantissa: probabilities within a few hundredths
        assert float(np.abs(a.prob - b.prob).mean()) < 0.05
