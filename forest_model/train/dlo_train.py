# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Train the DLO predictor on ground-truth post masks (`forest train --stage dlo`, its stage in
train/stages.py), from scratch or from a trained predictor's weights (`--init`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import time

import numpy as np
import torch
from tqdm import tqdm

from forest_model.dlo import (
    DloConfig,
    DloNet,
    DloPredictor,
    MaskEncoder,
    PoolMaskEncoder,
    collate_inputs,
    encode_inputs,
    encode_samples,
    load_vae_encoder,
)
from forest_model.errors import CheckpointError, ConfigError, InvalidInputError
from forest_model.stage1.sample import Sample
from forest_model.train.data import split_holdout
from forest_model.world.checkpoint import FORMAT_DLO, load_checkpoint
from forest_model.world.config import VAEConfig, WorldConfig

__all__ = ['TrainResult', 'mask_encoder', 'start_from', 'train_dlo']


@dataclass(frozen=True)
class TrainResult:
    """A trained predictor and its held-out figures."""

    predictor: DloPredictor
    train_mae_m: float
    val_mae_m: float
    n_train: int
    n_val: int
    seconds: float


def _mae(pred_frac: np.ndarray, samples: Sequence[Sample]) -> float:
    if not samples:
        return float('nan')
    width = np.array([s.bin_width_m for s in samples])
    truth = np.array([s.dlo_m for s in samples])
    return float(np.mean(np.abs(pred_frac * width - truth)))


def train_dlo(samples: Sequence[Sample], encoder: MaskEncoder, encoder_state: dict, *,
              cfg: DloConfig | None = None, iters: int = 2000, batch_size: int = 64,
              lr: float = 1e-3, weight_decay: float = 0.05, val_fraction: float = 0.1,
              seed: int = 0, device: str = 'cpu', flip: bool = True,
              init: dict[str, torch.Tensor] | None = None,
              progress: bool = True) -> TrainResult:
    """Train on (pre RGB, pre masks, ground-truth post masks) -> DLO / bin width, L1 loss.

    :param samples: Samples; successful stows with ground-truth post slots and finite LO
        before/after are used (the paper keeps successful stows only).
    :param encoder: the frozen mask backbone; ``encoder_state`` is stored to rebuild it.
    :param flip: also train on every event mirrored left-right (LO, hence DLO, is unchanged).
    :param init: DloNet weights (of cfg) to start from instead of random ones.
    """
    usable = [s for s in samples if s.success and s.post_slots.shape[0] == s.n_slots
              and math.isfinite(s.dlo_m) and s.bin_width_m > 0]
    if len(usable) < 2:
        raise InvalidInputError(f'samples: need >= 2 with post masks and LO, got {len(usable)}')
    if cfg is None:
        cfg = DloConfig(resolution=int(usable[0].pre_slots.shape[1]),
                        feature_dim=encoder.feature_dim, encoder=encoder.kind)
    start = time.perf_counter()
    n_val = max(1, int(round(val_fraction * len(usable)))) if len(usable) >= 10 else 0
    # whole bins on one side (a stow's post state is the next one's pre state)
    train, val = split_holdout(usable, n_val, seed, max_fraction=val_fraction)
    inputs = encode_samples(train, encoder, cfg, progress=progress)
    targets = torch.tensor([s.dlo_m / s.bin_width_m for s in train], dtype=torch.float32)
    if flip:
        inputs = inputs + [encode_inputs(encoder, cfg, s.pre_rgb[:, ::-1], s.pre_slots[:, :, ::-1],
                                         s.post_slots[:, :, ::-1]) for s in train]
        targets = torch.cat([targets, targets])

    torch.manual_seed(seed)
    net = DloNet(cfg)
    if init is not None:
        net.load_state_dict(init)
    net = net.to(device)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=max(iters, 1),
                                                pct_start=0.1)
    gen = torch.Generator().manual_seed(seed)
    bar = tqdm(range(iters), desc='dlo train', unit='it', disable=not progress)
    for _ in bar:
        idx = torch.randint(len(inputs), (min(batch_size, len(inputs)),), generator=gen)
        batch = {k: v.to(device) for k, v in collate_inputs([inputs[i] for i in idx]).items()}
        loss = torch.nn.functional.smooth_l1_loss(net(batch), targets[idx].to(device),
                                                  beta=0.01)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        bar.set_postfix(loss=f'{loss.item():.4f}')
    width = float(np.mean([s.bin_width_m for s in train]))
    predictor = DloPredictor(net.cpu(), encoder, bin_width_m=width,
                             meta={'iters': iters, 'seed': seed, 'n_train': len(train)})
    train_mae = _mae(predictor.predict_fraction(inputs[:len(train)]), train)
    val_mae = _mae(predictor.predict_fraction(encode_samples(val, encoder, cfg)), val)
    return TrainResult(predictor, train_mae, val_mae, len(train), len(val),
                       time.perf_counter() - start)


def mask_encoder(vae: str | None, resolution: int) -> tuple[MaskEncoder, dict]:
    """The frozen mask encoder to train with and its stored state: the VAE encoder of vae (a
    VAE or world checkpoint), else the parameter-free pooling encoder."""
    if vae:
        return load_vae_encoder(vae, resolution)
    encoder = PoolMaskEncoder(resolution)
    return encoder, {'grid': encoder.grid}


def _vae_config(state: dict) -> VAEConfig:
    return WorldConfig.from_dict(state['config']).vae


def start_from(init: str, vae: str | None, resolution: int
               ) -> tuple[DloPredictor, MaskEncoder, dict]:
    """The predictor of the DLO checkpoint init (`forest train --init`), the mask encoder to
    train with (vae's, checked against the predictor's, else the predictor's own) and that
    encoder's stored state."""
    try:
        predictor = DloPredictor.load(init)
    except CheckpointError as exc:
        raise CheckpointError(f'--init: {exc}') from exc
    init_state = load_checkpoint(init, FORMAT_DLO).get('encoder', {})
    cfg = predictor.cfg
    if cfg.resolution != resolution:
        raise ConfigError(f'--init: {init} is for {cfg.resolution} x {cfg.resolution} '
                          f'masks, the cache has {resolution} x {resolution}')
    if not vae:
        return predictor, predictor.encoder, init_state
    if cfg.encoder != 'vae':
        raise ConfigError(f'--vae: {init} uses the {cfg.encoder!r} mask encoder, not a '
                          f'VAE; leave --vae out')
    encoder, state = load_vae_encoder(vae, resolution)
    if _vae_config(state) != _vae_config(init_state):
        raise ConfigError(f'--vae: {vae} holds a mask VAE for {_vae_config(state)}, '
                          f'{init} was trained on one for {_vae_config(init_state)}')
    return predictor, encoder, state
