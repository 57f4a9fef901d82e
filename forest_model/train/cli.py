# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest train`: the mask VAE, the world model (FOREST-J/DI/SI) or the DLO predictor.

Recipe of the shipped checkpoints (forest_model/checkpoints/): one command,
forest_model/train/make_checkpoint.sh [WORK_DIR] (simulated stows at fixed seeds, stage 1,
the mask VAE, the world model on 2 DDP processes, the DLO predictor).

Multi-process (DDP) training: torchrun --nproc-per-node N -m forest_model.cli train ...
(gloo on CPU, nccl with --device cuda); --batch-size is per process.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import time

import torch

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.world.config import LOSS_WEIGHTINGS

__all__ = ['add_arguments', 'run']

_DEFAULT_ITERS = {'vae': 1500, 'world': 3000}
_DEFAULT_BATCH = {'vae': 64, 'world': 32}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split('\n', 2)[2]
    parser.add_argument('--stage', required=True, choices=('vae', 'world', 'dlo'),
                        help='vae: mask autoencoder; world: the diffusion world model; '
                             'dlo: the DLO predictor (forest_model.train.dlo_train)')
    parser.add_argument('--cache', required=True, help='sample cache of forest build-dataset')
    parser.add_argument('--out', required=True, help='checkpoint to write (.pt); training '
                        'curves go next to it (.png)')
    parser.add_argument('--preset', default='cpu', choices=('cpu', 'paper'),
                        help='model size: cpu (default, 2-core CPU) or paper (~50M, GPU)')
    parser.add_argument('--depth', type=int, help="world: DiT blocks (default: the preset's)")
    parser.add_argument('--width', type=int, help="world: DiT token width (default: the "
                        "preset's; a multiple of its heads)")
    parser.add_argument('--patch', type=int, help="world: patch size on the latent grid "
                        "(default: the preset's; must divide R / 8)")
    parser.add_argument('--geometry-map', action='store_true',
                        help='world: pixel-level geometry conditioning (WorldConfig.geometry_map)')
    parser.add_argument('--vae', help='mask VAE checkpoint (required for --stage world/dlo)')
    parser.add_argument('--iters', type=int, help='optimizer steps (default: vae 1500, '
                        'world 3000; dlo: its own)')
    parser.add_argument('--batch-size', type=int, help='masks (vae) or stows (world) per '
                        'step and process (default: vae 64, world 32)')
    parser.add_argument('--lr', type=float, help='peak learning rate (default: vae 2e-3, '
                        'world 5e-4); warm-up then cosine decay')
    parser.add_argument('--variant', default='J', choices=('J', 'DI', 'SI'),
                        help='FOREST-J trains on both modes, DI on direct, SI on sweep '
                             'inserts (default J)')
    parser.add_argument('--no-rgb', action='store_true', help='ablation: no pre-stow RGB tokens')
    parser.add_argument('--no-props', action='store_true', help='ablation: no property token')
    parser.add_argument('--sample-strength', type=float, default=1.0,
                        help='world: sampling strength stored in the checkpoint (1 = from pure '
                        'noise as in the paper; < 1 = SDEdit from the noised slot prior)')
    parser.add_argument('--sweep-strength', type=float, default=None,
                        help='world: sampling strength of sweep inserts (default: '
                        '--sample-strength)')
    parser.add_argument('--train-t-max', type=float, default=1.0,
                        help='world: train on timesteps below this fraction of the chain '
                        '(>= the sampling strengths; default 1 = all)')
    parser.add_argument('--train-t-power', type=float,
                        help="world: training timestep density ~ t^(power - 1) (default: the "
                        "preset's; 1 = uniform, the paper's; 2 favours the noisy end)")
    parser.add_argument('--mask-loss', type=float,
                        help="world: weight of the decoded new-item mask loss (BCE + Dice of "
                        "the VAE-decoded x_0 estimate; default: the preset's, 0 = the paper's "
                        'plain denoising MSE)')
    parser.add_argument('--mask-loss-t-min', type=float,
                        help='world: apply --mask-loss on timesteps from this fraction of the '
                        "chain up (default: the preset's)")
    parser.add_argument('--snap-iou', type=float, default=0.0,
                        help='world: keep-in-place threshold stored in the checkpoint: a '
                        'pre-existing item predicted with IoU >= this to its pre-stow mask is '
                        'returned unmoved (default 0 = off)')
    parser.add_argument('--no-residual-prior', action='store_true',
                        help='ablation: diffuse the post latent itself, as the paper does, '
                        'instead of its residual to the slot prior')
    parser.add_argument('--prediction', choices=('epsilon', 'v'),
                        help="world: what the denoiser predicts (default: the preset's; cpu v, "
                        'paper epsilon as in the paper)')
    parser.add_argument('--loss-weighting', choices=LOSS_WEIGHTINGS,
                        help="world: timestep weighting of the denoising MSE (default: the "
                        "preset's: uniform, the paper's)")
    parser.add_argument('--min-snr-gamma', type=float,
                        help='world: gamma of --loss-weighting min_snr')
    parser.add_argument('--mirror', action='store_true',
                        help='world: also train on the left-right mirror image of every '
                        'training stow (twice the stows; the held-out ones stay as they are)')
    parser.add_argument('--resume', action='store_true',
                        help='continue from --out if it exists (same config and --iters)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--eval-every', type=int, default=500,
                        help='steps between held-out evaluations and checkpoints (default '
                             '500; world only)')
    parser.add_argument('--holdout', type=int, default=48,
                        help='held-out samples for the periodic evaluation (default 48)')
    parser.add_argument('--export', help='world only: also write the slim shipped file '
                        '(EMA weights fp16 + VAE) here')
    parser.add_argument('--device', default='cpu', choices=('cpu', 'cuda'))
    parser.add_argument('--threads', type=int, default=0,
                        help='torch CPU threads per process (default 0: the cores of this '
                             'machine shared among the processes torchrun starts on it, at '
                             'least 1; make_checkpoint.sh uses 1 per DDP process)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def auto_threads() -> int:
    """Torch threads per process: this machine's usable cores over the processes torchrun
    runs on it (LOCAL_WORLD_SIZE; 1 without torchrun), at least 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    return max(1, (cores or 1) // max(1, int(os.environ.get('LOCAL_WORLD_SIZE', '1'))))


def _config(args):
    from forest_model.world.config import preset
    changes = {k: v for k, v in (('prediction', args.prediction),
                                 ('loss_weighting', args.loss_weighting),
                                 ('min_snr_gamma', args.min_snr_gamma),
                                 ('mask_loss', args.mask_loss),
                                 ('train_t_power', args.train_t_power),
                                 ('mask_loss_t_min', args.mask_loss_t_min),
                                 ('depth', args.depth), ('width', args.width),
                                 ('patch', args.patch),
                                 ('geometry_map', args.geometry_map or None)) if v is not None}
    return preset(args.preset, variant=args.variant, use_rgb=not args.no_rgb,
                  use_props=not args.no_props, residual_prior=not args.no_residual_prior,
                  sample_strength=args.sample_strength,
                  sweep_strength=args.sweep_strength, snap_iou=args.snap_iou,
                  train_t_max=args.train_t_max, **changes)


def _load_samples(args, config):
    from forest_model.stage1.cache import SampleCache
    from forest_model.train.data import select_samples
    if not Path(args.cache).is_dir():
        raise InvalidInputError(f'--cache: no such directory {args.cache!r}')
    samples = select_samples(SampleCache(args.cache), resolution=config.resolution,
                             max_slots=config.max_slots, modes=config.modes)
    if len(samples) < 20:
        raise InvalidInputError(f'--cache: only {len(samples)} usable samples in '
                                f'{args.cache!r} for variant {config.variant}')
    return samples


def _run_vae(args) -> int:
    from forest_model.train.data import slot_masks, split_holdout
    from forest_model.train.vae_train import train_vae
    from forest_model.world.checkpoint import FORMAT_VAE, VERSION, save_checkpoint

    config = _config(args).with_(variant='J')
    samples = _load_samples(args, config)
    train, held = split_holdout(samples, max(args.holdout, len(samples) // 10), args.seed)
    res = train_vae(slot_masks(train), slot_masks(held), config,
                    iters=args.iters or _DEFAULT_ITERS['vae'],
                    batch_size=args.batch_size or _DEFAULT_BATCH['vae'],
                    lr=args.lr or 2e-3, seed=args.seed, device=args.device,
                    progress=not args.no_progress)
    save_checkpoint({'format': FORMAT_VAE, 'version': VERSION, 'config': config.to_dict(),
                     'vae': res.vae.state_dict(), 'iou': res.iou, 'iou_small': res.iou_small,
                     'history': [list(h) for h in res.history], 'seconds': res.seconds},
                    args.out)
    from forest_model.train.curves import save_curves
    save_curves(Path(args.out).with_suffix('.png'), res.history,
                title=f'mask VAE: held-out IoU {res.iou:.3f} (small items {res.iou_small:.3f})')
    print(json.dumps({'stage': 'vae', 'out': args.out, 'iou': round(res.iou, 4),
                      'iou_small': round(res.iou_small, 4), 'seconds': round(res.seconds, 1)}))
    return 0


def _load_vae(path, config):
    from forest_model.world.checkpoint import FORMAT_VAE, load_checkpoint
    from forest_model.world.config import WorldConfig
    from forest_model.world.vae import MaskVAE

    if not path:
        raise InvalidInputError('--vae: required for --stage world')
    data = load_checkpoint(path, FORMAT_VAE, required=('vae',))
    vae_cfg = WorldConfig.from_dict(data['config'])
    keys = ('resolution', 'latent_channels', 'vae_widths')
    if any(getattr(vae_cfg, k) != getattr(config, k) for k in keys):
        raise ConfigError(f'--vae: {path} was trained for '
                          f'{ {k: getattr(vae_cfg, k) for k in keys} }, the preset needs '
                          f'{ {k: getattr(config, k) for k in keys} }')
    vae = MaskVAE(config)
    vae.load_state_dict(data['vae'])
    return vae.eval()


def _run_world(args) -> int:
    from forest_model.train import distributed
    from forest_model.train.data import encode_stows, mirror_sample, split_holdout
    from forest_model.train.world_train import export_checkpoint, train_world
    from forest_model.world.checkpoint import FORMAT_WORLD, load_checkpoint
    from forest_model.world.config import WorldConfig

    info = distributed.setup(args.device)
    try:
        config = _config(args)
        vae = _load_vae(args.vae, config)
        samples = _load_samples(args, config)
        train, held = split_holdout(samples, args.holdout, args.seed)
        if args.mirror:
            train = train + [mirror_sample(s) for s in train]
        t0 = time.perf_counter()
        stows = encode_stows(vae, train, geometry=config.geometry_map)
        if info.is_main:
            print(f'{config.model_name}: {len(train)} train / {len(held)} held-out stows '
                  f'encoded in {time.perf_counter() - t0:.1f} s')
        resume = None
        if args.resume and Path(args.out).is_file():
            resume = load_checkpoint(args.out, FORMAT_WORLD, required=('model', 'optimizer'))
            if WorldConfig.from_dict(resume['config']) != config:
                raise ConfigError(f'--resume: {args.out} was trained with another config')
        res = train_world(stows, held, config, vae, iters=args.iters or _DEFAULT_ITERS['world'],
                          batch_size=args.batch_size or _DEFAULT_BATCH['world'],
                          lr=args.lr or 5e-4, seed=args.seed, device=args.device,
                          eval_every=args.eval_every, out=args.out if info.is_main else None,
                          resume=resume, dist=info, progress=not args.no_progress)
        if info.is_main:
            if args.export:
                full = load_checkpoint(args.out, FORMAT_WORLD, required=('ema',))
                export_checkpoint(full, args.export)
            from forest_model.train.curves import save_curves
            save_curves(Path(args.out).with_suffix('.png'), res.loss_history,
                        res.eval_history, title=config.model_name,
                        baseline=res.baseline_n_iou)
            last = res.eval_history[-1] if res.eval_history else (res.step, None, None)
            print(json.dumps({'stage': 'world', 'model': config.model_name, 'out': args.out,
                              'steps': res.step, 'samples_per_s': round(res.samples_per_s, 1),
                              'seconds': round(res.seconds, 1), 'held_out_n_iou': last[1],
                              'held_out_o_iou': last[2],
                              'cp_gravity_n_iou': res.baseline_n_iou}))
    finally:
        distributed.cleanup(info)
    return 0


def run(args: argparse.Namespace) -> int:
    if args.threads < 0:
        raise InvalidInputError(f'--threads: expected >= 0 (0 = auto), got {args.threads}')
    torch.set_num_threads(args.threads or auto_threads())
    for name in ('iters', 'batch_size', 'eval_every'):
        value = getattr(args, name)
        if value is not None and value < (0 if name == 'eval_every' else 1):
            raise InvalidInputError(f'--{name.replace("_", "-")}: must be positive, got {value}')
    if args.device == 'cuda' and not torch.cuda.is_available():
        raise InvalidInputError('--device: cuda requested but no CUDA device is available')
    if args.stage == 'vae':
        return _run_vae(args)
    if args.stage == 'world':
        return _run_world(args)
    from forest_model.train import dlo_train
    return int(dlo_train.run(args) or 0)
