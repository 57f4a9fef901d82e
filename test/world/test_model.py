# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""WorldModel: predict shapes and errors, checkpoint round trip with weights_only=True."""

import numpy as np
import pytest
import torch

from forest_model.errors import CheckpointError, ConfigError, InvalidInputError
from forest_model.types import StowIntent, StowMode
from forest_model.world.batch import collate
from forest_model.world.checkpoint import FORMAT_WORLD, VERSION, half_state, save_checkpoint
from forest_model.world.config import WorldConfig, preset
from forest_model.world.decode import confidence, latent_medoid, medoid_sample, resolve_labels
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import MaskVAE

from .world_fixtures import perturb

R = 32
INTENTS = [StowIntent(StowMode.DIRECT_INSERT, (0.1, 0.2, 0.4, 1.0)),
           StowIntent(StowMode.SWEEP_INSERT, (0.5, 0.2, 0.8, 1.0), (0.4, 0.3, 1.0, 1.0))]
#: a product-like sampling config: SDEdit, prior-corrected decoding, keep-in-place.
SNAPPY = SamplingConfig(steps=4, samples=2, direct_strength=0.8, sweep_strength=0.9,
                        prior_decode=True, snap_iou=0.6)


def _inputs(n_pre=3):
    pre = np.zeros((n_pre + 1, R, R), bool)
    for k in range(1, n_pre + 1):
        pre[k, 12:32, 6 * k:6 * k + 5] = True
    rgb = np.random.default_rng(0).integers(0, 256, (R, R, 3), dtype=np.uint8)
    item = np.zeros((R, R), bool)
    item[8:24, 13:19] = True
    return pre, rgb, item, np.array([1, 0, 1, 1, 0, 0], np.float32)


@pytest.fixture
def model(tiny_config, test_seed):
    torch.manual_seed(test_seed)
    dit, vae = ForestDiT(tiny_config), MaskVAE(tiny_config.vae)
    perturb(dit, seed=test_seed, std=0.02)
    return WorldModel(tiny_config, dit, vae)


def _world_ckpt(model, path, half=False):
    ema = model.dit.state_dict()
    save_checkpoint({'format': FORMAT_WORLD, 'version': VERSION,
                     'config': model.config.to_dict(), 'sampling': SNAPPY.to_dict(),
                     'ema': half_state(ema) if half else ema,
                     'vae': model.vae.state_dict(), 'step': 1}, path)


def test_predict_shapes_and_dtypes(model):
    pre, rgb, item, props = _inputs()
    preds = model.predict(pre, rgb, item, props, INTENTS, steps=4, samples=3, seed=1)
    assert len(preds) == 2
    for p in preds:
        assert p.slots.shape == (4, R, R) and p.slots.dtype == bool
        assert p.prob.shape == (4, R, R) and p.prob.dtype == np.float32
        assert p.labels.shape == (R, R) and p.labels.dtype == np.uint16
        assert 0.0 <= p.confidence <= 1.0
        assert (p.slots.sum(0) <= 1).all()                       # overlaps resolved
        for k in range(4):
            assert np.array_equal(p.labels == k + 1, p.slots[k])
    # seeded: the same call twice in one process on one machine is the same computation,
    # so it gives the same bits (across machines and kernel sets it need not)
    again = model.predict(pre, rgb, item, props, INTENTS, steps=4, samples=3, seed=1)
    assert np.array_equal(again[1].prob, preds[1].prob)
    assert model.resolution == R and model.max_slots == 8 and model.name.startswith('FOREST-J')


def test_predict_many_matches_order(model):
    pre, rgb, item, props = _inputs()
    small = _inputs(1)
    reqs = [(pre, rgb, item, props, INTENTS[0]), (small[0], rgb, item, props, INTENTS[1])]
    preds = model.predict_many(reqs, steps=3)
    assert [p.slots.shape[0] for p in preds] == [4, 2]


def test_resolve_labels_argmax():
    prob = torch.zeros(2, 2, 2)
    prob[0, 0, 0], prob[1, 0, 0] = 0.6, 0.9      # overlap -> slot 1 (label 2)
    prob[0, 1, 1] = 0.7
    assert resolve_labels(prob).tolist() == [[2, 0], [0, 1]]


def test_medoid_sample_picks_the_outcome_most_samples_agree_on():
    def sample(new_col, old_col):
        s = torch.zeros(2, 8, 8, dtype=torch.bool)
        s[0, 0:4, new_col:new_col + 2] = True
        s[1, 4:8, old_col:old_col + 2] = True
        return s
    # samples 1 and 3 agree on the new item, 0/1/3 on the old one; 2 is the outlier.
    slots = torch.stack([sample(0, 0), sample(4, 0), sample(6, 6), sample(4, 0)])
    assert medoid_sample(slots) == 1                       # ties go to the first
    # new-item agreement alone: 0 and 2 differ from 1 = 3, so 1 still wins
    assert medoid_sample(slots[:, :1]) == 1
    assert medoid_sample(slots[:2]) == 0                   # n <= 2: the first sample
    empty = torch.zeros(3, 1, 8, 8, dtype=torch.bool)      # empty pairs agree fully
    assert medoid_sample(empty) == 0


def test_confidence_is_the_soft_iou_of_the_probabilities_to_the_mask():
    mask = torch.zeros(8, 8, dtype=torch.bool)
    mask[2:6, 1:4] = True
    far = torch.zeros(8, 8, dtype=torch.bool)
    far[0:3, 5:8] = True
    tol = 1e-6
    assert abs(float(confidence(mask.float(), mask)) - 1.0) < tol    # identical: full
    assert abs(float(confidence(far.float(), mask))) < tol           # disjoint: none
    assert float(confidence(torch.zeros(8, 8), torch.zeros(8, 8, dtype=torch.bool))) == 0.0
    assert float(confidence(far.float(), torch.zeros(8, 8, dtype=torch.bool))) == 0.0
    # soft: probability 0.5 on exactly the mask's pixels is half an agreement
    assert abs(float(confidence(0.5 * mask.float(), mask)) - 0.5) < tol
    # more probability inside the mask raises it, more outside lowers it
    inside = [float(confidence(a * mask.float(), mask)) for a in (0.1, 0.4, 0.7, 1.0)]
    assert all(x < y for x, y in zip(inside, inside[1:])), inside
    outside = [float(confidence(mask.float() + b * far.float(), mask))
               for b in (0.0, 0.3, 0.6, 1.0)]
    assert all(x > y for x, y in zip(outside, outside[1:])), outside
    # a probability blob sliding away from the mask agrees less and less
    shifted = [float(confidence(torch.roll(mask, k, dims=1).float(), mask)) for k in range(4)]
    assert all(x > y for x, y in zip(shifted, shifted[1:])), shifted
    # batched, (..., R, R) -> (...), and always in [0, 1]
    g = torch.Generator().manual_seed(0)
    prob = torch.rand(5, 3, 8, 8, generator=g)
    masks = torch.rand(5, 3, 8, 8, generator=g) > 0.5
    got = confidence(prob, masks)
    assert got.shape == (5, 3)
    assert bool(((got >= 0) & (got <= 1)).all()), got
    for i, j in ((0, 0), (4, 2)):
        assert abs(float(got[i, j]) - float(confidence(prob[i, j], masks[i, j]))) < tol


@pytest.mark.parametrize('bad', ['too_many', 'slot0', 'dtype', 'rgb', 'item', 'props',
                                 'empty', 'steps'])
def test_invalid_inputs(model, bad):
    pre, rgb, item, props = _inputs()
    intents, kw = INTENTS, {}
    if bad == 'too_many':
        pre = np.zeros((9, R, R), bool)
    elif bad == 'slot0':
        pre[0, 0, 0] = True
    elif bad == 'dtype':
        pre = pre.astype(np.uint8)
    elif bad == 'rgb':
        rgb = rgb[:, :, :2]
    elif bad == 'item':
        item = np.zeros((R, R + 1), bool)
    elif bad == 'props':
        props = np.zeros(5)
    elif bad == 'empty':
        intents = []
    elif bad == 'steps':
        kw = {'steps': 0}
    with pytest.raises(InvalidInputError):
        model.predict(pre, rgb, item, props, intents, **kw)


@pytest.mark.parametrize('half', [False, True])
def test_checkpoint_round_trip(model, tmp_path, half):
    path = tmp_path / 'w.pt'
    _world_ckpt(model, path, half)
    raw = torch.load(path, weights_only=True)
    assert raw['format'] == FORMAT_WORLD
    loaded = WorldModel.load(path)
    assert loaded.sampling == SNAPPY                   # the checkpoint's sampling config
    pre, rgb, item, props = _inputs()
    a = model.predict(pre, rgb, item, props, INTENTS[:1], sampling=SNAPPY, steps=3)[0]
    b = loaded.predict(pre, rgb, item, props, INTENTS[:1], steps=3)[0]
    if half:
        assert np.abs(a.prob - b.prob).max() < 0.05
    else:
        for name, value in model.dit.state_dict().items():
            assert torch.equal(loaded.dit.state_dict()[name], value), name  # exact: stored
        np.testing.assert_allclose(a.prob, b.prob, atol=1e-5, rtol=0)


def test_checkpoint_errors(model, tmp_path):
    with pytest.raises(CheckpointError, match='no such file'):
        WorldModel.load(tmp_path / 'missing.pt')
    path = tmp_path / 'w.pt'
    _world_ckpt(model, path)
    data = path.read_bytes()
    cut = tmp_path / 'cut.pt'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(CheckpointError, match='truncated'):
        WorldModel.load(cut)
    other = tmp_path / 'other.pt'
    torch.save({'format': 'something-else', 'version': 1}, other)
    with pytest.raises(CheckpointError, match='format'):
        WorldModel.load(other)


def test_config_of_an_older_checkpoint_loads_with_the_paper_defaults(tiny_config):
    """Checkpoints written before residual_prior / prediction / intent_map existed were
    epsilon models on the post latent: from_dict must read them as such."""
    old = {k: v for k, v in tiny_config.to_dict().items()
           if k not in ('residual_prior', 'prediction', 'intent_map')}
    cfg = WorldConfig.from_dict(old)
    assert (cfg.residual_prior, cfg.prediction, cfg.intent_map) == (False, 'epsilon', False)
    assert WorldConfig.from_dict(preset('cpu').to_dict()) == preset('cpu')
    assert (preset('cpu').prediction, preset('paper').prediction) == ('v', 'epsilon')


def test_version_1_checkpoint_loads_with_its_sampling_settings(model, tmp_path):
    """Version 1 kept sampling and training fields in the model config: the sampling ones
    become the checkpoint's SamplingConfig, the training ones are dropped; a model that
    used an option since removed fails with a message naming it."""
    v1 = {**model.config.to_dict(), 'kl_weight': 1e-5, 'schedule': 'linear',
          'loss_weighting': 'uniform', 'min_snr_gamma': 0.0, 'geometry_map': False,
          'train_t_max': 1.0, 'train_t_power': 1.0, 'mask_loss': 0.0, 'mask_loss_t_min': 0.0,
          'sample_strength': 0.8, 'sweep_strength': None, 'prior_decode': True,
          'snap_iou': 0.6}
    path = tmp_path / 'v1.pt'
    save_checkpoint({'format': FORMAT_WORLD, 'version': 1, 'config': v1,
                     'ema': model.dit.state_dict(), 'vae': model.vae.state_dict(),
                     'step': 1}, path)
    loaded = WorldModel.load(path)
    assert loaded.config == model.config
    assert loaded.sampling == SamplingConfig(direct_strength=0.8, sweep_strength=0.8,
                                             prior_decode=True, snap_iou=0.6)
    for removed in ({'geometry_map': True}, {'schedule': 'cosine'}):
        save_checkpoint({'format': FORMAT_WORLD, 'version': 1, 'config': {**v1, **removed},
                         'ema': model.dit.state_dict(), 'vae': model.vae.state_dict()}, path)
        with pytest.raises(CheckpointError, match=next(iter(removed))):
            WorldModel.load(path)


def test_each_stow_samples_at_its_modes_strength(model):
    """(direct, sweep) strengths in one packed batch: a stow's latents do not depend on the
    strength of the other stows (packed attention, deterministic DDIM), and a sweep at
    strength 1 differs from the same sweep started from its prior."""
    pre, rgb, item, props = _inputs()
    batch = collate(model.encode(pre, rgb, item, props, INTENTS), max_slots=model.max_slots)
    direct = batch.order.index(0)
    split = list(batch.n_slots)

    def run(direct, sweep):
        sampling = SamplingConfig(steps=10, direct_strength=direct, sweep_strength=sweep)
        z = model.sample_latents(batch, torch.Generator().manual_seed(3), sampling)
        return torch.split(z, split)

    mixed, same, full = run(0.5, 1.0), run(0.5, 0.5), run(1.0, 1.0)
    # The runs pack the same stows but start them at other timesteps, so the GEMMs compose
    # differently and the kernels (MKL's AVX-512 ones, for one) may round differently: equal
    # up to float32 rounding carried through 10 DDIM steps of latents of order 1.
    close = {'atol': 1e-4, 'rtol': 1e-4}
    torch.testing.assert_close(mixed[direct], same[direct], **close)
    torch.testing.assert_close(mixed[1 - direct], full[1 - direct], **close)
    assert float((mixed[1 - direct] - same[1 - direct]).abs().max()) > 0.1
    assert SamplingConfig(sweep_strength=0.8).strengths == (1.0, 0.8)
    assert model.sampling.strengths == (1.0, 1.0)


def test_prior_corrected_decoding_returns_unmoved_slots_exactly(model):
    """A slot sampled at its prior latent decodes to its prior mask pixel for pixel; with
    prior_decode off it comes back through the VAE."""
    pre, rgb, item, props = _inputs()
    stows = model.encode(pre, rgb, item, props, INTENTS)
    batch = collate(stows, max_slots=model.max_slots)
    prob = model.decode_batch(batch.slot_prior(), batch, stows, prior_decode=True)
    masks = np.concatenate([stows[i].prior_masks for i in batch.order])
    assert np.array_equal(prob.numpy(), masks.astype(np.float32))
    assert masks[0].any() and not masks[0][pre[1:].any(0)].all()   # slot 0: the placed item
    plain = model.decode_batch(batch.slot_prior(), batch, stows, prior_decode=False)
    assert not np.array_equal(plain.numpy(), masks.astype(np.float32))


@pytest.mark.parametrize('field', ['direct_strength', 'sweep_strength'])
@pytest.mark.parametrize('bad', [0.0, 1.5, -1.0])
def test_strengths_are_validated(field, bad):
    with pytest.raises(ConfigError, match=field):
        SamplingConfig(**{field: bad})
    with pytest.raises(ConfigError, match='snap_iou'):
        SamplingConfig(snap_iou=1.5)


def test_keep_in_place_snaps_only_slots_near_their_pre_stow_mask(model):
    pre, rgb, item, props = _inputs(n_pre=3)
    prior_masks = pre.copy()
    prior_masks[0] = item
    prob = torch.zeros(4, R, R)
    prob[0] = torch.from_numpy(item.astype(np.float32))               # the new item
    prob[1, 13:32, 6:11] = 0.9              # slot 1: one row shorter (IoU 19/20)
    prob[2, 0:10, 0:10] = 0.9               # slot 2: moved far away (IoU 0)
    prob[3, 12:32, 18:23] = 0.6             # slot 3: exactly in place
    out = prob.clone()
    WorldModel.keep_in_place(out, prior_masks, 0.9)
    # exact below: a snapped slot is its 0/1 pre-stow mask copied in, the others are untouched
    assert torch.equal(out[1], torch.from_numpy(pre[1].astype(np.float32)))  # exact: copy
    assert torch.equal(out[2], prob[2]) and torch.equal(out[0], prob[0])  # exact: untouched
    assert torch.equal(out[3], torch.from_numpy(pre[3].astype(np.float32)))  # exact: copy
    off = prob.clone()
    WorldModel.keep_in_place(off, prior_masks, 0.0)          # snap_iou 0: off
    assert torch.equal(off, prob)  # exact: snap_iou 0 leaves every value untouched
    out = prob.clone()
    WorldModel.keep_in_place(out, prior_masks, 0.97)
    assert torch.equal(out[1], prob[1])  # exact: untouched (0.95 < 0.97, kept as predicted)


def test_the_new_item_is_kept_at_its_prior_only_from_its_own_threshold(model):
    pre, rgb, item, props = _inputs(n_pre=1)
    prior_masks = pre.copy()
    prior_masks[0] = item                           # the new item's slot prior
    near = np.roll(item, 1, axis=1)                 # sampled one pixel to the right
    prob = torch.from_numpy(np.stack([near, pre[1]]).astype(np.float32)) * 0.8
    inter, union = (near & item).sum(), (near | item).sum()
    out = prob.clone()
    WorldModel.keep_in_place(out, prior_masks, 0.6)          # new_snap_iou 0: off
    assert torch.equal(out[0], prob[0])  # exact: untouched
    out = prob.clone()
    WorldModel.keep_in_place(out, prior_masks, 0.0, new_snap=inter / union - 0.01)
    assert torch.equal(out[0], torch.from_numpy(item.astype(np.float32)))  # exact: copy
    assert torch.equal(out[1], prob[1])  # exact: untouched (snap_iou 0: as sampled)
    out = prob.clone()
    WorldModel.keep_in_place(out, prior_masks, 0.0, new_snap=inter / union + 0.01)
    assert torch.equal(out[0], prob[0])  # exact: untouched
    with pytest.raises(ConfigError, match='new_snap_iou'):
        SamplingConfig(new_snap_iou=-0.1)


def test_a_model_without_priors_refuses_sdedit_and_prior_decoding(tiny_config, test_seed):
    cfg = tiny_config.with_(slot_prior=False, residual_prior=False)
    torch.manual_seed(test_seed)
    plain = WorldModel(cfg, ForestDiT(cfg), MaskVAE(cfg.vae))
    pre, rgb, item, props = _inputs()
    with pytest.raises(InvalidInputError, match='no slot prior .* strength 1'):
        plain.predict(pre, rgb, item, props, INTENTS, sampling=SNAPPY)
    with pytest.raises(InvalidInputError, match='prior-corrected decoding off'):
        plain.predict(pre, rgb, item, props, INTENTS,
                      sampling=SamplingConfig(steps=2, prior_decode=True))
    out = plain.predict(pre, rgb, item, props, INTENTS,
                        sampling=SamplingConfig(steps=2, samples=2, snap_iou=0.6))
    assert len(out) == 2 and out[0].slots.shape == pre.shape


def test_a_direct_insert_decodes_only_its_latent_medoid(model):
    """Of a direct insert's samples only the one whose latents lie closest to the others' is
    decoded (with its prior-corrected decoding, keep-in-place and labels as every sample
    had); a sweep insert's are all decoded and the masks' medoid is chosen."""
    pre, rgb, item, props = _inputs()
    sampling = SNAPPY.with_(samples=5)
    stows = model.encode(pre, rgb, item, props, INTENTS)
    batch = collate(stows, max_slots=model.max_slots)
    latents = model.sample_latents(batch, torch.Generator().manual_seed(sampling.seed),
                                   sampling, 5)
    full = model.decode_batch(latents, batch, stows, True, 5)
    preds = model.predict(pre, rgb, item, props, INTENTS, sampling=sampling)
    start = 0
    for j, i in enumerate(batch.order):
        s = batch.n_slots[j]
        z = latents[start:start + 5 * s].unflatten(0, (5, s))
        p = full[start:start + 5 * s].unflatten(0, (5, s)).clone()
        start += 5 * s
        model.keep_in_place(p, stows[i].prior_masks, sampling.snap_iou, sampling.new_snap_iou)
        slots = resolve_labels(p)[:, None] == torch.arange(1, s + 1)[:, None, None]
        if INTENTS[i].mode == StowMode.DIRECT_INSERT:
            chosen = latent_medoid(z)
            # the rows decoded alone are the rows of the full decode: the VAE decodes each
            # latent on its own, but batch size changes the kernels' blocking, so equal up to
            # float32 rounding (a pixel at 0.5 may fall either side)
            assert np.allclose(preds[i].prob, p[chosen].numpy(), atol=1e-4)
            assert (preds[i].slots != slots[chosen].numpy()).mean() <= 1e-3
        else:
            assert (preds[i].slots != slots[medoid_sample(slots)].numpy()).mean() <= 1e-3


def test_the_latent_medoid_is_the_sample_closest_to_the_others():
    z = torch.zeros(4, 2, 1, 2, 2)
    z[1] += 1.0                 # samples 0, 2, 3 agree; 1 lies apart
    z[3] -= 0.1                 # 3 is near the crowd, on the far side from 1
    assert latent_medoid(z) == 0                      # 0 and 2 tie: the first
    z[0] -= 0.5
    assert latent_medoid(z) == 2
