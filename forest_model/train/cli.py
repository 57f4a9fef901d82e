# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest train`: one stage of a training recipe (train/recipes.py): the mask VAE, the world
model (FOREST-J/DI/SI) or the DLO predictor.

The shipped checkpoints (forest_model/checkpoints/) come from the recipe cpu:
forest_model/train/make_checkpoint.sh [WORK_DIR] simulates its data, builds the sample
cache and runs `forest train --recipe cpu` for each stage (the world stage on 2 DDP
processes). Flags override single values of the recipe; the checkpoint stores the recipe
it was trained with and the sampling config it will predict with.

Multi-process (DDP) training: torchrun --nproc-per-node N -m forest_model.cli train ...
(gloo on CPU, nccl with --device cuda); --batch-size is over all processes.

Adapting a trained model to recordings of another cell (fine-tuning): --init CKPT starts
from CKPT's weights instead of random ones, with a fresh optimizer from step 0.
  forest train --stage placement --recipe adapt \\
      --init forest_model/checkpoints/forest_cpu_j.pt --cache CACHE --out placement.pt
  forest train --stage world --recipe adapt --init forest_model/checkpoints/forest_cpu_j.pt \\
      --placement placement.pt --cache CACHE --out world.pt --export forest_my_cell.pt
  forest train --stage dlo --recipe adapt --init forest_model/checkpoints/dlo_cpu.pt \\
      --cache CACHE --out dlo_my_cell.pt
Placement stage: CKPT holds a placement network (a world checkpoint with the learned prior,
or a placement checkpoint); training starts from its weights. The world stage without
--placement keeps the placement network of its --init checkpoint.
World stage: CKPT is an exported file (its EMA weights) or a full --out checkpoint (its
training weights); the model and its EMA both start from them. The architecture, the mask
VAE (unless --vae names one of the same config) and the sampling config (unless
--direct-strength, --sweep-strength or --snap-iou override it) are CKPT's; an architecture
flag (--depth, --no-rgb, ...) that disagrees with CKPT is an error. The stored recipe names
CKPT (file name, step, SHA-256). DLO stage: CKPT is a DLO checkpoint; its mask encoder is
reused unless --vae names a VAE of the same config. The recipe adapt (train/recipes.py)
holds the fine-tuning settings; --init works with every recipe.

Held-out stows (world stage): --holdout of them, whole bins, at most 10 % of the cache and
never so many that fewer than 20 stows are left to train on (the run says when it holds out
fewer than asked).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time
from typing import Any

import torch

from forest_model.errors import CheckpointError, ConfigError, InvalidInputError
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import override, values_from
from forest_model.stage1.cache import open_caches
from forest_model.stage1.sample import with_item
from forest_model.train import distributed, dlo_train
from forest_model.train.curves import save_curves
from forest_model.train.data import encode_samples, select_samples, slot_masks, split_holdout
from forest_model.train.placement_train import train_placement
from forest_model.train.recipes import RECIPES, InitFrom, Recipe, prior_free_sampling, recipe
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import export_checkpoint, train_world
from forest_model.world.checkpoint import (
    FORMAT_PLACEMENT,
    FORMAT_VAE,
    FORMAT_WORLD,
    VERSION,
    load_checkpoint,
    save_checkpoint,
)
from forest_model.world.config import WorldConfig
from forest_model.world.placement import (
    PlacementConfig,
    PlacementNet,
    placement_from_dict,
    placement_to_dict,
)
from forest_model.world.precision import PrecisionSettings, resolve_precision
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import load_vae, vae_from_state

__all__ = ['MIN_TRAIN_STOWS', 'TRAIN_SAMPLING', 'add_arguments', 'auto_threads', 'load_placement',
           'resolve_recipe', 'run']

#: the sampling settings `forest train` stores in a world checkpoint other than the recipe's.
TRAIN_SAMPLING = ('direct_strength', 'sweep_strength', 'snap_iou', 'new_snap_iou')

#: world stage: the fewest stows the held-out split leaves for training.
MIN_TRAIN_STOWS = 20


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split('\n', 2)[2]
    parser.add_argument('--stage', required=True, choices=('vae', 'placement', 'world', 'dlo'),
                        help='vae: mask autoencoder; placement: the learned placement prior '
                             '(a U-Net, world/placement.py) of recipes whose model has '
                             'learned_prior; world: the diffusion world model; dlo: the DLO '
                             'predictor (forest_model.train.dlo_train)')
    parser.add_argument('--recipe', default='cpu', choices=sorted(RECIPES),
                        help='training recipe (default cpu, the shipped checkpoints: '
                             '2-core CPU; paper: the ~50M model for a GPU)')
    parser.add_argument('--cache', required=True, nargs='+', metavar='DIR',
                        help='sample cache(s) of forest build-dataset: several train on '
                             'their stows together (e.g. one cache per world or induct camera)')
    parser.add_argument('--out', required=True, help='checkpoint to write (.pt); training '
                        'curves go next to it (.png)')
    parser.add_argument('--vae', help='mask VAE: a `forest train --stage vae` checkpoint or a '
                        'world checkpoint (its VAE). Required for --stage world unless --init '
                        'gives one; --stage dlo without it: the parameter-free pooling mask '
                        "encoder, or with --init, its checkpoint's encoder")
    parser.add_argument('--placement', metavar='CKPT',
                        help='world: the learned placement prior, a `forest train --stage '
                             'placement` checkpoint or a world checkpoint holding one; '
                             'required for a model with learned_prior unless --init holds one')
    parser.add_argument('--init', metavar='CKPT',
                        help='placement/world/dlo: start from the weights of CKPT '
                             '(fine-tuning; see below): a world checkpoint, exported or full '
                             '(placement: one holding a placement network, or a placement '
                             'checkpoint), or a DLO checkpoint')
    over = parser.add_argument_group('overrides of the recipe (default: its values)')
    over.add_argument('--iters', type=int, help='optimizer steps of the stage')
    over.add_argument('--batch-size', type=int, help='masks (vae), stows (world, over all '
                      'processes) or events (dlo) per step')
    over.add_argument('--lr', type=float, help='peak learning rate; warm-up then cosine decay')
    over.add_argument('--seed', type=int, help='random seed')
    over.add_argument('--eval-every', type=int,
                      help='world: steps between held-out evaluations and checkpoints')
    over.add_argument('--holdout', type=int, help='world: held-out stows for them')
    parser.add_argument('--max-stows', type=int, metavar='N',
                        help='train on the first N usable stows of the cache only (cache '
                             'order = bag order; for learning curves over the amount of data)')
    over.add_argument('--variant', choices=('J', 'DI', 'SI'),
                      help='FOREST-J trains on both modes, DI on direct, SI on sweep inserts')
    over.add_argument('--no-rgb', action='store_true', help='ablation: no pre-stow RGB tokens')
    over.add_argument('--no-props', action='store_true', help='ablation: no property token')
    over.add_argument('--no-residual-prior', action='store_true',
                      help='ablation: diffuse the post latent itself, as the paper does, '
                           'instead of its residual to the slot prior')
    over.add_argument('--no-slot-prior', action='store_true',
                      help='ablation: no slot-prior latent on the noisy tokens (the paper)')
    over.add_argument('--no-intent-map', action='store_true',
                      help='ablation: intents through AdaLN only, no intent map (the paper)')
    prior = over.add_mutually_exclusive_group()
    prior.add_argument('--learned-prior', dest='learned_prior', action='store_const',
                       const=True, help="world: the new item's slot prior from the learned "
                                        'placement network (--placement); also with --init, '
                                        'whose DiT weights fit either prior')
    prior.add_argument('--no-learned-prior', dest='learned_prior', action='store_const',
                       const=False, help="world: the new item's slot prior is copy-paste + "
                                         'gravity')
    over.add_argument('--prediction', choices=('epsilon', 'v'),
                      help='world: what the denoiser predicts (the paper: epsilon)')
    over.add_argument('--depth', type=int, help='world: DiT blocks')
    over.add_argument('--width', type=int, help='world: DiT token width (a multiple of heads)')
    over.add_argument('--patch', type=int, help='world: patch size on the latent grid (must '
                      'divide R / 8)')
    add_arguments_of(over, SamplingConfig, TRAIN_SAMPLING, from_checkpoint=True,
                     note='world: stored in the checkpoint:', left_to="the recipe's")
    parser.add_argument('--resume', action='store_true',
                        help='continue from --out if it exists (same recipe and --iters)')
    parser.add_argument('--export', help='world only: also write the slim shipped file '
                        '(EMA weights fp16 + VAE) here')
    parser.add_argument('--device', default='cpu', choices=('cpu', 'cuda'))
    add_arguments_of(parser, PrecisionSettings, note='world:')
    parser.add_argument('--threads', type=int, default=0,
                        help='torch CPU threads per process (default 0: the cores of this '
                             'machine shared among the processes torchrun starts on it, at '
                             'least 1)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def auto_threads() -> int:
    """Torch threads per process: this machine's usable cores over the processes torchrun
    runs on it (LOCAL_WORLD_SIZE; 1 without torchrun), at least 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    return max(1, (cores or 1) // max(1, int(os.environ.get('LOCAL_WORLD_SIZE', '1'))))


def _model_flags(args: argparse.Namespace) -> dict[str, tuple[str, Any]]:
    """The model fields the command line sets: field -> (flag, value)."""
    flags = {'variant': ('--variant', args.variant),
             'prediction': ('--prediction', args.prediction),
             'depth': ('--depth', args.depth), 'width': ('--width', args.width),
             'patch': ('--patch', args.patch)}
    for name, field in (('no_rgb', 'use_rgb'), ('no_props', 'use_props'),
                        ('no_residual_prior', 'residual_prior'),
                        ('no_slot_prior', 'slot_prior'), ('no_intent_map', 'intent_map')):
        flags[field] = ('--' + name.replace('_', '-'), False if getattr(args, name) else None)
    flags['learned_prior'] = ('--learned-prior' if getattr(args, 'learned_prior', None)
                              else '--no-learned-prior', getattr(args, 'learned_prior', None))
    return {k: v for k, v in flags.items() if v[1] is not None}


def resolve_recipe(args: argparse.Namespace, init: dict[str, Any] | None = None) -> Recipe:
    """The recipe named by --recipe with the command line's overrides applied.

    :param init: the world checkpoint of --init (loaded): the model config and the sampling
        config are its own, and a model flag that disagrees with it is a ConfigError.
    """
    base = recipe(args.recipe)
    flags = _model_flags(args)
    if init is None:
        model = base.model.with_(**{k: v for k, (_, v) in flags.items()})
        sampling = base.sampling
    else:
        model = WorldConfig.from_dict(init['config'])
        learned = getattr(args, 'learned_prior', None)
        if learned is not None:               # the prior is an input: the DiT weights fit
            model = model.with_(learned_prior=learned)
        for name, (flag, value) in flags.items():
            if getattr(model, name) != value:
                raise ConfigError(f'{flag}: {args.init} has {name}={getattr(model, name)!r}, '
                                  f'the flag asks for {value!r}; --init keeps the architecture '
                                  f'of its checkpoint (leave {flag} out)')
        sampling = SamplingConfig.from_dict(init['sampling'])
        base = base.with_(init=InitFrom.of_file(args.init, init.get('step', 0)))
    if not (model.slot_prior or model.residual_prior):
        for flag in ('direct_strength', 'sweep_strength'):
            value = getattr(args, flag)
            if value is not None and value != 1.0:
                raise ConfigError(f'--{flag.replace("_", "-")}: a model without slot prior and '
                                  f'residual prior samples from pure noise (strength 1), got '
                                  f'{value}')
    sampling = prior_free_sampling(model, sampling)
    out = base.with_(model=model, seed=args.seed,
                     sampling=override(sampling, values_from(args, SamplingConfig,
                                                             TRAIN_SAMPLING)))
    out = out.with_(args.stage, iters=args.iters, batch_size=args.batch_size, lr=args.lr)
    return out.with_('world', eval_every=args.eval_every, holdout=args.holdout)


def _load_samples(args, config: WorldConfig, rec: Recipe | None = None):
    caches = open_caches(args.cache)
    samples = [s for cache in caches
               for s in select_samples(cache, resolution=config.resolution,
                                       max_slots=config.max_slots, modes=config.modes)]
    if getattr(args, 'max_stows', None) is not None:
        samples = samples[:args.max_stows]
    if rec is not None and rec.item != 'post':
        samples = with_item(samples, rec.item)        # the item the node will be served
    if len(samples) < 20:
        raise InvalidInputError(f'--cache: only {len(samples)} usable samples in '
                                f'{" ".join(str(c.path) for c in caches)} for variant '
                                f'{config.variant}')
    return samples


def _run_vae(args, rec: Recipe) -> int:
    config = rec.model.with_(variant='J')
    samples = _load_samples(args, config)
    train, held = split_holdout(samples, max(rec.world.holdout, len(samples) // 10), rec.seed)
    res = train_vae(slot_masks(train), slot_masks(held), config.vae, rec.vae, seed=rec.seed,
                    device=args.device, progress=not args.no_progress)
    save_checkpoint({'format': FORMAT_VAE, 'version': VERSION, 'config': config.to_dict(),
                     'recipe': rec.to_dict(), 'vae': res.vae.state_dict(), 'iou': res.iou,
                     'iou_small': res.iou_small, 'history': [list(h) for h in res.history],
                     'seconds': res.seconds}, args.out)
    save_curves(Path(args.out).with_suffix('.png'), res.history,
                title=f'mask VAE: held-out IoU {res.iou:.3f} (small items {res.iou_small:.3f})')
    print(json.dumps({'stage': 'vae', 'recipe': rec.name, 'out': args.out,
                      'iou': round(res.iou, 4), 'iou_small': round(res.iou_small, 4),
                      'seconds': round(res.seconds, 1)}))
    return 0


def _run_placement(args, rec: Recipe) -> int:
    config = rec.model
    init = load_placement(args.init, flag='--init') if args.init else None
    if init is not None and init.config.resolution != config.resolution:
        raise ConfigError(f'--init: a placement network for R = {init.config.resolution}, '
                          f'the recipe has R = {config.resolution}')
    samples = _load_samples(args, config, rec)
    # The world stage's split: the placement prior never sees the world's held-out stows.
    train, held = split_holdout(samples, rec.world.holdout, rec.seed, min_train=MIN_TRAIN_STOWS)
    res = train_placement(train, held, PlacementConfig(resolution=config.resolution),
                          rec.placement, seed=rec.seed, device=args.device,
                          progress=not args.no_progress, init=init)
    last = res.eval_history[-1] if res.eval_history else (rec.placement.iters, None, None)
    save_checkpoint({'format': FORMAT_PLACEMENT, 'version': VERSION, 'config': config.to_dict(),
                     'recipe': rec.to_dict(), 'placement': placement_to_dict(res.net),
                     'history': {'loss': [list(x) for x in res.loss_history],
                                 'eval': [list(x) for x in res.eval_history],
                                 'baseline': list(res.baseline), 'seconds': res.seconds}},
                    args.out)
    save_curves(Path(args.out).with_suffix('.png'), res.loss_history, res.eval_history,
                title=f'placement prior: held-out new-item IoU {last[1]:.3f} / {last[2]:.3f}'
                      if last[1] is not None else 'placement prior',
                baseline=res.baseline[0], labels=('direct IoU', 'sweep IoU',
                                                  'copy-paste+gravity, direct'))
    print(json.dumps({'stage': 'placement', 'recipe': rec.name, 'out': args.out,
                      'held_out_iou_direct': last[1], 'held_out_iou_sweep': last[2],
                      'cp_gravity_direct': res.baseline[0], 'cp_gravity_sweep': res.baseline[1],
                      'seconds': round(res.seconds, 1)}))
    return 0


def load_placement(path: str | os.PathLike, flag: str = '--placement') -> PlacementNet:
    """The placement network of a `forest train --stage placement` checkpoint or of a world
    checkpoint that holds one."""
    data = load_checkpoint(path, (FORMAT_PLACEMENT, FORMAT_WORLD))
    if 'placement' not in data:
        raise CheckpointError(f'{flag}: {path} holds no placement network')
    try:
        return placement_from_dict(data['placement'])
    except (RuntimeError, ValueError, TypeError, KeyError, ConfigError) as exc:
        raise CheckpointError(f'{flag}: {path} does not read ({exc})') from exc


def _placement_for(args, config: WorldConfig, init: dict[str, Any] | None
                   ) -> PlacementNet | None:
    """The placement prior of a world run: --placement, else --init's; None without
    learned_prior."""
    if not config.learned_prior:
        if getattr(args, 'placement', None):
            raise InvalidInputError('--placement: the model does not use the learned prior '
                                    '(give --learned-prior, or leave --placement out)')
        return None
    if getattr(args, 'placement', None):
        net = load_placement(args.placement)
    elif init is not None and 'placement' in init:
        net = placement_from_dict(init['placement'])
    else:
        raise InvalidInputError('--placement: required for a model with the learned placement '
                                'prior (`forest train --stage placement` makes one)')
    if net.config.resolution != config.resolution:
        raise ConfigError(f'--placement: a network for R = {net.config.resolution}, the model '
                          f'has R = {config.resolution}')
    return net


def _same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k].float(), b[k].float()) for k in a)


def _world_init(path: str) -> dict[str, Any]:
    """The world checkpoint of --init, loaded; CheckpointError when it has no weights."""
    try:
        data = load_checkpoint(path, FORMAT_WORLD, required=('vae', 'sampling'))
    except CheckpointError as exc:
        raise CheckpointError(f'--init: {exc}') from exc
    if 'model' not in data and 'ema' not in data:
        raise CheckpointError(f'--init: {path} holds neither model nor ema weights')
    return data


def _run_world(args, rec: Recipe, init: dict[str, Any] | None) -> int:
    info = distributed.setup(args.device)
    try:
        config = rec.model
        if init is not None and not args.vae:
            vae = vae_from_state({'config': init['config'], 'state': init['vae']}, config.vae,
                                 f'--init: {args.init}')
        elif not args.vae:
            raise InvalidInputError('--vae: required for --stage world (unless --init gives '
                                    'one)')
        else:
            vae, _ = load_vae(args.vae, config.vae)
            if (init is not None and info.is_main
                    and not _same_weights(vae.state_dict(), init['vae'])):
                print(f'note: --vae {args.vae} has other weights than the VAE of --init '
                      f"{args.init}; the DiT starts from weights trained on the latter's "
                      f'latents', file=sys.stderr)
        placement = _placement_for(args, config, init)
        samples = _load_samples(args, config, rec)
        train, held = split_holdout(samples, rec.world.holdout, rec.seed,
                                    min_train=MIN_TRAIN_STOWS)
        if len(held) < rec.world.holdout and info.is_main:
            print(f'--holdout: {len(held)} held-out stows, not {rec.world.holdout}: of '
                  f'{len(samples)} usable stows at most 10 % (whole bins) are held out and '
                  f'at least {MIN_TRAIN_STOWS} are kept for training')
        t0 = time.perf_counter()
        stows = encode_samples(vae, train, placement=placement)
        precision = resolve_precision(args.precision, args.device)
        if info.is_main:
            start = '' if rec.init is None else (f', from {rec.init.path} (step '
                                                  f'{rec.init.step})')
            print(f'{config.model_name} (recipe {rec.name}{start}): {len(train)} train / '
                  f'{len(held)} held-out stows encoded in {time.perf_counter() - t0:.1f} s; '
                  f'precision {precision.describe()}')
        resume = None
        if args.resume and Path(args.out).is_file():
            resume = load_checkpoint(args.out, FORMAT_WORLD, required=('model', 'optimizer'))
            if not _same_but_iters(resume.get('recipe'), rec):
                raise ConfigError(f'--resume: {args.out} was trained with another recipe '
                                  f'(only --iters may change)')
        weights = None if init is None else init.get('model', init.get('ema'))
        start_prior = (placement_from_dict(init['placement'])
                       if init is not None and 'placement' in init and config.learned_prior
                       and getattr(args, 'placement', None) else None)
        res = train_world(stows, held, rec, vae, device=args.device,
                          out=args.out if info.is_main else None, resume=resume,
                          init=weights, dist=info, progress=not args.no_progress,
                          placement=placement, precision=precision,
                          start_placement=start_prior)
        if info.is_main:
            if args.export:
                full = load_checkpoint(args.out, FORMAT_WORLD, required=('ema',))
                export_checkpoint(full, args.export)
            save_curves(Path(args.out).with_suffix('.png'), res.loss_history,
                        res.eval_history, title=config.model_name,
                        baseline=res.baseline_n_iou)
            kept = [e for e in res.eval_history if e[0] == res.kept_step]
            last = (kept or res.eval_history or [(res.step, None, None)])[-1]
            if res.start_eval is not None and last[1] is not None:
                gain = last[1] - res.start_eval[0]
                print(f'held-out N-IoU ({len(held)} stows): start {res.start_eval[0]:.3f} -> '
                      f'this run (step {last[0]}) {last[1]:.3f}, {gain:+.3f}: '
                      + ('it beats its start' if gain > 0 else
                         'the start kept (no step beat it)' if last[0] == 0 else
                         'it does not beat its start'))
            print(json.dumps({'stage': 'world', 'recipe': rec.name, 'model': config.model_name,
                              'out': args.out, 'steps': res.step,
                              'precision': precision.name,
                              'samples_per_s': round(res.samples_per_s, 1),
                              'seconds': round(res.seconds, 1), 'held_out_n_iou': last[1],
                              'held_out_o_iou': last[2],
                              'cp_gravity_n_iou': res.baseline_n_iou,
                              'kept_step': res.kept_step,
                              'start_n_iou': None if res.start_eval is None
                              else res.start_eval[0]}))
    finally:
        distributed.cleanup(info)
    return 0


def _same_but_iters(stored: dict[str, Any] | None, rec: Recipe) -> bool:
    """Whether a checkpoint's stored recipe is rec up to the world stage's iters."""
    if stored is None:
        return False
    try:
        old = Recipe.from_dict(stored)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f'--resume: the recipe stored in the checkpoint does not read '
                          f'({exc})') from exc
    return old.with_('world', iters=rec.world.iters) == rec


def run(args: argparse.Namespace) -> int:
    if args.threads < 0:
        raise InvalidInputError(f'--threads: expected >= 0 (0 = auto), got {args.threads}')
    torch.set_num_threads(args.threads or auto_threads())
    for name in ('iters', 'batch_size', 'eval_every', 'holdout', 'max_stows'):
        value = getattr(args, name)
        if value is not None and value < (0 if name in ('eval_every', 'holdout') else 1):
            raise InvalidInputError(f'--{name.replace("_", "-")}: must be positive, got {value}')
    if args.device == 'cuda' and not torch.cuda.is_available():
        raise InvalidInputError('--device: cuda requested but no CUDA device is available')
    if args.init and args.stage == 'vae':
        raise InvalidInputError('--init: only for --stage placement, world and dlo (the mask '
                                'VAE is taken from the world checkpoint)')
    init = _world_init(args.init) if args.init and args.stage == 'world' else None
    rec = resolve_recipe(args, init)
    if args.stage == 'vae':
        return _run_vae(args, rec)
    if args.stage == 'placement':
        return _run_placement(args, rec)
    if args.stage == 'world':
        return _run_world(args, rec, init)
    return int(dlo_train.run(args, rec) or 0)
