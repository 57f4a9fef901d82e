# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""WorldModel: predict shapes and errors, checkpoint round trip with weights_only=True."""

import numpy as np
import pytest
import torch

from forest_model.errors import CheckpointError, InvalidInputError
from forest_model.types import StowIntent, StowMode
from forest_model.world.checkpoint import FORMAT_WORLD, VERSION, half_state, save_checkpoint
from forest_model.world.decode import medoid_sample, resolve_labels
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.vae import MaskVAE

from .world_fixtures import perturb

R = 32
INTENTS = [StowIntent(StowMode.DIRECT_INSERT, (0.1, 0.2, 0.4, 1.0)),
           StowIntent(StowMode.SWEEP_INSERT, (0.5, 0.2, 0.8, 1.0), (0.4, 0.3, 1.0, 1.0))]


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
    dit, vae = ForestDiT(tiny_config), MaskVAE(tiny_config)
    perturb(dit, seed=test_seed, std=0.02)
    return WorldModel(tiny_config, dit, vae)


def _world_ckpt(model, path, half=False):
    ema = model.dit.state_dict()
    save_checkpoint({'format': FORMAT_WORLD, 'version': VERSION,
                     'config': model.config.to_dict(),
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
    pre, rgb, item, props = _inputs()
    a = model.predict(pre, rgb, item, props, INTENTS[:1], steps=3)[0]
    b = loaded.predict(pre, rgb, item, props, INTENTS[:1], steps=3)[0]
    if half:
        assert np.abs(a.prob - b.prob).max() < 0.05
    else:
        for name, value in model.dit.state_dict().items():     # the weights, bit for bit
            assert torch.equal(loaded.dit.state_dict()[name], value), name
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
    """Checkpoints written before residual_prior / prediction / min_snr_gamma existed were
    epsilon models on the post latent: from_dict must read them as such."""
    from forest_model.world.config import WorldConfig, preset

    old = {k: v for k, v in tiny_config.to_dict().items()
           if k not in ('residual_prior', 'prediction', 'min_snr_gamma', 'intent_map',
                        'loss_weighting')}
    cfg = WorldConfig.from_dict(old)
    assert (cfg.residual_prior, cfg.prediction, cfg.min_snr_gamma) == (False, 'epsilon', 0.0)
    assert not cfg.intent_map and cfg.loss_weighting == 'uniform'
    gamma5 = WorldConfig.from_dict({**old, 'prediction': 'v', 'min_snr_gamma': 5.0})
    assert gamma5.loss_weighting == 'min_snr'                  # the previous cpu preset
    assert WorldConfig.from_dict(preset('cpu').to_dict()) == preset('cpu')
    assert (preset('cpu').prediction, preset('paper').prediction) == ('v', 'epsilon')


def test_each_stow_samples_at_its_modes_strength(model):
    """(direct, sweep) strengths in one packed batch: a stow's latents do not depend on the
    strength of the other stows (packed attention, deterministic DDIM), and a sweep at
    strength 1 differs from the same sweep started from its prior."""
    from forest_model.world.batch import collate

    pre, rgb, item, props = _inputs()
    batch = collate(model.encode(pre, rgb, item, props, INTENTS), max_slots=model.max_slots)
    direct = batch.order.index(0)
    split = list(batch.n_slots)

    def run(strength):
        z = model.sample_latents(batch, 10, torch.Generator().manual_seed(3), strength)
        return torch.split(z, split)

    mixed, same, full = run((0.5, 1.0)), run(0.5), run(1.0)
    # The runs pack the same stows but start them at other timesteps, so the GEMMs compose
    # differently and the kernels (MKL's AVX-512 ones, for one) may round differently: equal
    # up to float32 rounding carried through 10 DDIM steps of latents of order 1.
    close = {'atol': 1e-4, 'rtol': 1e-4}
    torch.testing.assert_close(mixed[direct], same[direct], **close)
    torch.testing.assert_close(mixed[1 - direct], full[1 - direct], **close)
    assert float((mixed[1 - direct] - same[1 - direct]).abs().max()) > 0.1
    assert model.config.with_(sweep_strength=0.8).strengths == (1.0, 0.8)
    assert model.config.strengths == (1.0, 1.0)


def test_prior_corrected_decoding_returns_unmoved_slots_exactly(model):
    """A slot sampled at its prior latent decodes to its prior mask pixel for pixel; with
    prior_decode off it comes back through the VAE."""
    from forest_model.world.batch import collate

    pre, rgb, item, props = _inputs()
    stows = model.encode(pre, rgb, item, props, INTENTS)
    batch = collate(stows, max_slots=model.max_slots)
    prob = model.decode_batch(batch.slot_prior(), batch, stows)
    masks = np.concatenate([stows[i].prior_masks for i in batch.order])
    assert np.array_equal(prob.numpy(), masks.astype(np.float32))
    assert masks[0].any() and not masks[0][pre[1:].any(0)].all()   # slot 0: the placed item
    plain = WorldModel(model.config.with_(prior_decode=False), model.dit, model.vae)
    assert not np.array_equal(plain.decode_batch(batch.slot_prior(), batch, stows).numpy(),
                              masks.astype(np.float32))


@pytest.mark.parametrize('bad', [0.0, 1.5, -1.0])
def test_sweep_strength_is_validated(tiny_config, bad):
    from forest_model.errors import ConfigError

    with pytest.raises(ConfigError, match='sweep_strength'):
        tiny_config.with_(sweep_strength=bad)


def test_keep_in_place_snaps_only_slots_near_their_pre_stow_mask(model):
    pre, rgb, item, props = _inputs(n_pre=3)
    prior_masks = pre.copy()
    prior_masks[0] = item
    prob = torch.zeros(4, R, R)
    prob[0] = torch.from_numpy(item.astype(np.float32))               # the new item
    prob[1, 13:32, 6:11] = 0.9              # slot 1: one row shorter (IoU 19/20)
    prob[2, 0:10, 0:10] = 0.9               # slot 2: moved far away (IoU 0)
    prob[3, 12:32, 18:23] = 0.6             # slot 3: exactly in place
    snapped = WorldModel(model.config.with_(snap_iou=0.9), model.dit, model.vae)
    out = prob.clone()
    snapped._keep_in_place(out, prior_masks)
    assert torch.equal(out[1], torch.from_numpy(pre[1].astype(np.float32)))
    assert torch.equal(out[2], prob[2]) and torch.equal(out[0], prob[0])
    assert torch.equal(out[3], torch.from_numpy(pre[3].astype(np.float32)))
    off = prob.clone()
    model._keep_in_place(off, prior_masks)          # snap_iou 0: off
    assert torch.equal(off, prob)
    strict = WorldModel(model.config.with_(snap_iou=0.97), model.dit, model.vae)
    out = prob.clone()
    strict._keep_in_place(out, prior_masks)
    assert torch.equal(out[1], prob[1])             # 0.95 < 0.97: kept as predicted
    from forest_model.errors import ConfigError
    with pytest.raises(ConfigError, match='snap_iou'):
        model.config.with_(snap_iou=1.5)
