# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The DLO predictor: training on GT post masks, checkpoint round trip, VAE backbone."""

from evaluation.scenes import make_chain
import numpy as np
import pytest
import torch

from forest_model.checkpoints import default_dlo_path
from forest_model.dlo import DloPredictor, PoolMaskEncoder, load_vae_encoder
from forest_model.errors import CheckpointError, InvalidInputError
from forest_model.train.dlo_train import train_dlo
from forest_model.world.checkpoint import FORMAT_DLO
from forest_model.world.config import WorldConfig
from forest_model.world.vae import MaskVAE

R = 32


@pytest.fixture(scope='module')
def samples():
    rng = np.random.default_rng(3)
    out = []
    for b in range(24):
        out += make_chain(rng, r=R, length=3, n0=int(rng.integers(0, 3)), bin_id=f'b{b}',
                          mode=b % 2, width_m=float(rng.uniform(0.3, 0.6)))
    return out


@pytest.fixture(scope='module')
def trained(samples, test_seed):
    torch.manual_seed(test_seed)
    enc = PoolMaskEncoder(R, grid=8)
    return train_dlo(samples, enc, {'grid': 8}, iters=400, batch_size=32, seed=test_seed,
                     progress=False)


def test_training_beats_the_mean_and_round_trips(trained, samples, tmp_path):
    truth = np.array([s.dlo_m for s in samples])
    mean_mae = float(np.mean(np.abs(truth - truth.mean())))
    # measured 0.50-0.54 of the mean predictor's MAE over seeds 0-4 (0.58-0.64 at 200 steps,
    # where a 0.6 bound failed one seed)
    assert trained.train_mae_m < 0.7 * mean_mae
    path = tmp_path / 'dlo.pt'
    torch.save(trained.predictor.checkpoint({'grid': 8}), path)
    assert path.stat().st_size < 2 * 1024 * 1024
    raw = torch.load(path, weights_only=True)
    assert raw['format'] == FORMAT_DLO and raw['config']['encoder'] == 'pool'
    loaded = DloPredictor.load(path)
    s = samples[5]
    a = trained.predictor.predict(s.pre_rgb, s.pre_slots, s.post_slots,
                                  bin_width_m=s.bin_width_m)
    b = loaded.predict(s.pre_rgb, s.pre_slots, s.post_slots, bin_width_m=s.bin_width_m)
    assert a == pytest.approx(b, abs=1e-6)
    batch = loaded.predict_batch([s.pre_rgb] * 2, [s.pre_slots] * 2,
                                 [s.post_slots, s.pre_slots], s.bin_width_m)
    assert batch.shape == (2,) and batch[0] == pytest.approx(b, abs=1e-6)


def test_bad_inputs_and_files(trained, tmp_path):
    with pytest.raises(CheckpointError, match='no such file'):
        DloPredictor.load(tmp_path / 'missing.pt')
    bad = tmp_path / 'bad.pt'
    bad.write_bytes(b'not a checkpoint')
    with pytest.raises(CheckpointError):
        DloPredictor.load(bad)
    pred = trained.predictor
    with pytest.raises(InvalidInputError, match='post_slots'):
        pred.predict(np.zeros((R, R, 3), np.uint8), np.zeros((2, R, R), bool),
                     np.zeros((3, R, R), bool))


def test_vae_backbone_is_frozen_and_stored(samples, tmp_path):
    cfg = WorldConfig(resolution=R, vae_widths=(4, 8, 8), patch=1, rgb_patch=16,
                      width=32, heads=2)
    torch.manual_seed(0)
    vae = MaskVAE(cfg.vae)
    vae_path = tmp_path / 'vae.pt'
    torch.save({'format': 'forest-vae', 'version': 1, 'config': cfg.to_dict(),
                'vae': vae.state_dict()}, vae_path)
    enc, state = load_vae_encoder(vae_path, R)
    assert enc.feature_dim == cfg.latent_channels * (R // 8) ** 2
    result = train_dlo(samples[:20], enc, state, iters=5, batch_size=8, progress=False)
    assert not any(p.requires_grad for p in enc.vae.parameters())
    path = tmp_path / 'dlo_vae.pt'
    torch.save(result.predictor.checkpoint(state), path)
    loaded = DloPredictor.load(path)
    s = samples[0]
    assert loaded.predict(s.pre_rgb, s.pre_slots, s.post_slots) == pytest.approx(
        result.predictor.predict(s.pre_rgb, s.pre_slots, s.post_slots), abs=1e-6)


def test_a_predictor_in_the_earlier_format_loads(tmp_path):
    """DLO checkpoints were once written without format and version, marked by 'kind' (the
    shipped dlo_cpu.pt until 2026-12-15): the shipped predictor rewritten that way loads and
    predicts the same."""
    raw = torch.load(default_dlo_path(), weights_only=True)
    assert raw['format'] == 'forest-dlo'
    legacy = {k: v for k, v in raw.items() if k not in ('format', 'version')}
    legacy['kind'] = 'forest_dlo'
    torch.save(legacy, tmp_path / 'legacy.pt')
    old, new = DloPredictor.load(tmp_path / 'legacy.pt'), DloPredictor.load(default_dlo_path())
    assert old.resolution == new.resolution == 64
    s = make_chain(np.random.default_rng(0), r=64, length=1, n0=2, bin_id='b')[0]
    assert old.predict(s.pre_rgb, s.pre_slots, s.post_slots) == \
        new.predict(s.pre_rgb, s.pre_slots, s.post_slots)       # the same weights, the same call
