# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Train the DLO predictor on ground-truth post masks (`forest train --stage dlo`), from
scratch or from a trained predictor's weights (`--init`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import asdict, dataclass
import math
from pathlib import Path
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
from forest_model.stage1.cache import open_caches
from forest_model.stage1.sample import Sample
from forest_model.train.data import split_holdout
from forest_model.train.recipes import InitFrom, Recipe
from forest_model.world.checkpoint import FORMAT_DLO, load_checkpoint, save_checkpoint
from forest_model.world.config import VAEConfig, WorldConfig

__all__ = ['TrainResult', 'run', 'train_dlo']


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


def _encoder(args: argparse.Namespace, resolution: int) -> tuple[MaskEncoder, dict]:
    vae_path = getattr(args, 'vae', None)
    if vae_path:
        return load_vae_encoder(vae_path, resolution)
    encoder = PoolMaskEncoder(resolution)
    return encoder, {'grid': encoder.grid}


def _vae_config(state: dict) -> VAEConfig:
    return WorldConfig.from_dict(state['config']).vae


def _from_init(args: argparse.Namespace, resolution: int
               ) -> tuple[DloPredictor, MaskEncoder, dict]:
    """The predictor of --init, the mask encoder to train with (--vae's, checked against
    the predictor's, else the predictor's own) and that encoder's stored state."""
    try:
        predictor = DloPredictor.load(args.init)
    except CheckpointError as exc:
        raise CheckpointError(f'--init: {exc}') from exc
    init_state = load_checkpoint(args.init, FORMAT_DLO).get('encoder', {})
    cfg = predictor.cfg
    if cfg.resolution != resolution:
        raise ConfigError(f'--init: {args.init} is for {cfg.resolution} x {cfg.resolution} '
                          f'masks, the cache has {resolution} x {resolution}')
    if not getattr(args, 'vae', None):
        return predictor, predictor.encoder, init_state
    if cfg.encoder != 'vae':
        raise ConfigError(f'--vae: {args.init} uses the {cfg.encoder!r} mask encoder, not a '
                          f'VAE; leave --vae out')
    encoder, state = load_vae_encoder(args.vae, resolution)
    if _vae_config(state) != _vae_config(init_state):
        raise ConfigError(f'--vae: {args.vae} holds a mask VAE for {_vae_config(state)}, '
                          f'{args.init} was trained on one for {_vae_config(init_state)}')
    return predictor, encoder, state


def run(args: argparse.Namespace, recipe: Recipe) -> int:
    """`forest train --stage dlo`: args.cache, args.out, args.vae, args.init, args.device;
    iterations, batch, learning rate and seed from recipe (train/recipes.py, with the command
    line's overrides)."""
    # One thread: the net is small and the 2 shared cores are oversubscribed otherwise.
    torch.set_num_threads(1)
    caches = open_caches(args.cache)
    samples = [s for cache in caches for s in tqdm(cache, total=len(cache), desc='load cache',
                                                   unit='ev', leave=False)]
    if getattr(args, 'max_stows', None) is not None:
        samples = samples[:args.max_stows]
    if not samples:
        raise InvalidInputError(f'--cache: no samples in {[str(c.path) for c in caches]}')
    resolution = int(samples[0].pre_slots.shape[1])
    cfg, weights, extra = None, None, {}
    if getattr(args, 'init', None):
        init, encoder, state = _from_init(args, resolution)
        cfg, weights = init.cfg, init.net.state_dict()
        extra['init'] = asdict(InitFrom.of_file(args.init, init.meta.get('iters', 0)))
    else:
        encoder, state = _encoder(args, resolution)
    result = train_dlo(samples, encoder, state, cfg=cfg, init=weights, iters=recipe.dlo.iters,
                       batch_size=recipe.dlo.batch_size, lr=recipe.dlo.lr, seed=recipe.seed,
                       device=getattr(args, 'device', None) or 'cpu',
                       progress=not getattr(args, 'no_progress', False))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(result.predictor.checkpoint(state, train_mae_m=result.train_mae_m,
                                                val_mae_m=result.val_mae_m, **extra), out)
    size_kb = out.stat().st_size / 1024
    start = f' (from {extra["init"]["path"]})' if extra else ''
    print(f'dlo{start}: {result.n_train} train / {result.n_val} held-out events, '
          f'MAE train {result.train_mae_m:.4f} m, held-out {result.val_mae_m:.4f} m, '
          f'{result.seconds:.0f} s; wrote {out} ({size_kb:.0f} KiB)')
    return 0
