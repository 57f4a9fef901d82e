# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The stages of a training recipe (train/recipes.py) as functions of configs: a TrainRun
(what a stage reads and writes, and where it runs) and a Recipe with a front end's overrides
applied (resolve_recipe). `forest train` (train/cli.py) parses its flags into them and prints
what a stage returns; every stage writes its checkpoint and its curves (.png next to it).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
import os
from pathlib import Path
import sys
import time
from typing import Any

import torch
from tqdm import tqdm

from forest_model.errors import CheckpointError, ConfigError, InvalidInputError
from forest_model.settings import override
from forest_model.stage1.cache import open_caches
from forest_model.stage1.sample import Sample, with_item
from forest_model.train import distributed
from forest_model.train.curves import save_curves
from forest_model.train.data import encode_samples, select_samples, slot_masks, split_holdout
from forest_model.train.dlo_train import mask_encoder, start_from, train_dlo
from forest_model.train.placement_train import train_placement
from forest_model.train.recipes import InitFrom, Recipe, prior_free_sampling, recipe
from forest_model.train.vae_train import train_vae
from forest_model.train.world_train import WorldResult, export_checkpoint, train_world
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
from forest_model.world.vae import MaskVAE, load_vae, vae_from_state

__all__ = ['MIN_TRAIN_STOWS', 'MODEL_SETTINGS', 'Overrides', 'STAGES', 'TRAIN_SAMPLING',
           'TrainRun', 'auto_threads', 'load_placement', 'load_samples', 'placement_for',
           'placement_project',
           'resolve_recipe', 'run_dlo', 'run_placement', 'run_vae', 'run_world', 'train_stage',
           'world_init']

STAGES = ('vae', 'placement', 'world', 'dlo')
#: the sampling settings a world checkpoint stores other than the recipe's.
TRAIN_SAMPLING = ('direct_strength', 'sweep_strength', 'snap_iou', 'new_snap_iou')
#: the model settings (WorldConfig) a front end may change; with --init they must agree with
#: its checkpoint's, except learned_prior (an input: the DiT weights fit either prior).
MODEL_SETTINGS = ('variant', 'use_rgb', 'use_props', 'residual_prior', 'slot_prior',
                  'intent_map', 'learned_prior', 'prediction', 'depth', 'width', 'patch')
#: world stage: the fewest stows the held-out split leaves for training.
MIN_TRAIN_STOWS = 20


@dataclass(frozen=True)
class TrainRun:
    """What one stage reads and writes, and where it runs (`forest train`'s inputs)."""

    stage: str
    #: sample caches of forest build-dataset, trained on together.
    cache: tuple[str, ...]
    #: the checkpoint to write.
    out: str
    #: a mask VAE (a vae or world checkpoint): the world stage's, the DLO stage's encoder.
    vae: str | None = None
    #: world: the learned placement prior (a placement or world checkpoint).
    placement: str | None = None
    #: the checkpoint whose weights the stage starts from (fine-tuning).
    init: str | None = None
    #: the first N usable stows of the caches only.
    max_stows: int | None = None
    #: world: continue from out if it exists.
    resume: bool = False
    #: world: also write the slim shipped file here.
    export: str | None = None
    device: str = 'cpu'
    precision: PrecisionSettings = field(default_factory=PrecisionSettings)
    #: torch CPU threads per process; 0: auto_threads().
    threads: int = 0
    progress: bool = True

    def __post_init__(self):
        if self.threads < 0:
            raise InvalidInputError(f'--threads: expected >= 0 (0 = auto), got {self.threads}')
        if self.stage not in STAGES:
            raise ConfigError(f'stage: expected one of {", ".join(STAGES)}, got '
                              f'{self.stage!r}')
        if self.max_stows is not None and self.max_stows < 1:
            raise InvalidInputError(f'--max-stows: must be positive, got {self.max_stows}')
        if self.init and self.stage == 'vae':
            raise InvalidInputError('--init: only for --stage placement, world and dlo (the '
                                    'mask VAE is taken from the world checkpoint)')


@dataclass(frozen=True)
class Overrides:
    """What a front end changes in a recipe; a value of None (settings.CHECKPOINT) keeps the
    recipe's (with --init, the checkpoint's model and sampling)."""

    #: model settings (MODEL_SETTINGS).
    model: Mapping[str, Any] = field(default_factory=dict)
    #: sampling settings (TRAIN_SAMPLING).
    sampling: Mapping[str, Any] = field(default_factory=dict)
    #: recipe settings (seed).
    recipe: Mapping[str, Any] = field(default_factory=dict)
    #: world stage settings (eval_every, holdout).
    world: Mapping[str, Any] = field(default_factory=dict)
    #: iters, batch_size and lr of the stage trained.
    stage: Mapping[str, Any] = field(default_factory=dict)
    #: setting -> the option that set it, for messages (default --name-with-dashes).
    options: Mapping[str, str] = field(default_factory=dict)

    def option(self, name: str) -> str:
        return self.options.get(name, '--' + name.replace('_', '-'))


def auto_threads() -> int:
    """Torch threads per process: this machine's usable cores over the processes torchrun
    runs on it (LOCAL_WORLD_SIZE; 1 without torchrun), at least 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    return max(1, (cores or 1) // max(1, int(os.environ.get('LOCAL_WORLD_SIZE', '1'))))


def _model_of(base: WorldConfig, changes: Mapping[str, Any], over: Overrides,
              init: dict[str, Any] | None, init_path: str | None) -> WorldConfig:
    """base with changes, or init's model, which every change but learned_prior must match."""
    if init is None:
        return base.with_(**changes)
    model = WorldConfig.from_dict(init['config'])
    if changes.get('learned_prior') is not None:  # the prior is an input: the DiT weights fit
        model = model.with_(learned_prior=changes['learned_prior'])
    for name, value in changes.items():
        if getattr(model, name) != value:
            flag = over.option(name)
            raise ConfigError(f'{flag}: {init_path} has {name}={getattr(model, name)!r}, '
                              f'the flag asks for {value!r}; --init keeps the architecture '
                              f'of its checkpoint (leave {flag} out)')
    return model


def resolve_recipe(name: str, stage: str, over: Overrides | None = None,
                   init: dict[str, Any] | None = None, init_path: str | None = None) -> Recipe:
    """The named recipe with over's changes for a run of stage.

    :param init: the world checkpoint (loaded) of init_path that the run starts from: the
        model and the sampling config are its own, and a model change that disagrees with
        it is a ConfigError.
    """
    over = over or Overrides()
    base = recipe(name)
    changes = {k: v for k, v in over.model.items() if v is not None}
    model = _model_of(base.model, changes, over, init, init_path)
    sampling = base.sampling
    if init is not None:
        sampling = SamplingConfig.from_dict(init['sampling'])
        base = base.with_(init=InitFrom.of_file(init_path, init.get('step', 0)))
    if not (model.slot_prior or model.residual_prior):
        for key in ('direct_strength', 'sweep_strength'):
            value = over.sampling.get(key)
            if value is not None and value != 1.0:
                raise ConfigError(f'{over.option(key)}: a model without slot prior and '
                                  f'residual prior samples from pure noise (strength 1), got '
                                  f'{value}')
    sampling = override(prior_free_sampling(model, sampling), over.sampling)
    out = base.with_(model=model, sampling=sampling, **over.recipe)
    return out.with_(stage, **over.stage).with_('world', **over.world)


def load_samples(run: TrainRun, config: WorldConfig, rec: Recipe | None = None
                 ) -> list[Sample]:
    """The usable stows of run's caches for config (its resolution, slots and modes), the
    new item rec.item's."""
    caches = open_caches(run.cache)
    samples = [s for cache in caches
               for s in select_samples(cache, resolution=config.resolution,
                                       max_slots=config.max_slots, modes=config.modes)]
    if run.max_stows is not None:
        samples = samples[:run.max_stows]
    if rec is not None and rec.item != 'post':
        samples = with_item(samples, rec.item)        # the item the node will be served
    if len(samples) < 20:
        raise InvalidInputError(f'--cache: only {len(samples)} usable samples in '
                                f'{" ".join(str(c.path) for c in caches)} for variant '
                                f'{config.variant}')
    return samples


def run_vae(run: TrainRun, rec: Recipe) -> dict[str, Any]:
    """The mask VAE stage; its summary."""
    config = rec.model.with_(variant='J')
    samples = load_samples(run, config)
    train, held = split_holdout(samples, max(rec.world.holdout, len(samples) // 10), rec.seed)
    res = train_vae(slot_masks(train), slot_masks(held), config.vae, rec.vae, seed=rec.seed,
                    device=run.device, progress=run.progress)
    save_checkpoint({'format': FORMAT_VAE, 'version': VERSION, 'config': config.to_dict(),
                     'recipe': rec.to_dict(), 'vae': res.vae.state_dict(), 'iou': res.iou,
                     'iou_small': res.iou_small, 'history': [list(h) for h in res.history],
                     'seconds': res.seconds}, run.out)
    save_curves(Path(run.out).with_suffix('.png'), res.history,
                title=f'mask VAE: held-out IoU {res.iou:.3f} (small items {res.iou_small:.3f})')
    return {'stage': 'vae', 'recipe': rec.name, 'out': run.out, 'iou': round(res.iou, 4),
            'iou_small': round(res.iou_small, 4), 'seconds': round(res.seconds, 1)}


def placement_project(rec: Recipe, init: PlacementNet | None) -> bool:
    """How the trained prior's mask is read: the recipe's PlacementRecipe.project, else a
    fine-tune's start's (a start trained unprojected stays so), else PlacementConfig's."""
    if rec.placement.project is not None:
        return bool(rec.placement.project)
    return init.config.project if init is not None else PlacementConfig().project


def run_placement(run: TrainRun, rec: Recipe) -> dict[str, Any]:
    """The learned placement prior's stage, on the world stage's training split; its summary."""
    config = rec.model
    init = load_placement(run.init, flag='--init') if run.init else None
    if init is not None and init.config.resolution != config.resolution:
        raise ConfigError(f'--init: a placement network for R = {init.config.resolution}, '
                          f'the recipe has R = {config.resolution}')
    samples = load_samples(run, config, rec)
    # The world stage's split: the placement prior never sees the world's held-out stows.
    train, held = split_holdout(samples, rec.world.holdout, rec.seed, min_train=MIN_TRAIN_STOWS)
    res = train_placement(train, held, PlacementConfig(resolution=config.resolution,
                                                       project=placement_project(rec, init)),
                          rec.placement, seed=rec.seed, device=run.device,
                          progress=run.progress, init=init)
    last = res.eval_history[-1] if res.eval_history else (rec.placement.iters, None, None)
    save_checkpoint({'format': FORMAT_PLACEMENT, 'version': VERSION, 'config': config.to_dict(),
                     'recipe': rec.to_dict(), 'placement': placement_to_dict(res.net),
                     'history': {'loss': [list(x) for x in res.loss_history],
                                 'eval': [list(x) for x in res.eval_history],
                                 'baseline': list(res.baseline), 'seconds': res.seconds}},
                    run.out)
    save_curves(Path(run.out).with_suffix('.png'), res.loss_history, res.eval_history,
                title=f'placement prior: held-out new-item IoU {last[1]:.3f} / {last[2]:.3f}'
                      if last[1] is not None else 'placement prior',
                baseline=res.baseline[0], labels=('direct IoU', 'sweep IoU',
                                                  'copy-paste+gravity, direct'))
    return {'stage': 'placement', 'recipe': rec.name, 'out': run.out,
            'held_out_iou_direct': last[1], 'held_out_iou_sweep': last[2],
            'cp_gravity_direct': res.baseline[0], 'cp_gravity_sweep': res.baseline[1],
            'seconds': round(res.seconds, 1)}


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


def placement_for(run: TrainRun, config: WorldConfig, init: dict[str, Any] | None
                  ) -> PlacementNet | None:
    """The placement prior of a world run: run.placement, else init's; None without
    learned_prior."""
    if not config.learned_prior:
        if run.placement:
            raise InvalidInputError('--placement: the model does not use the learned prior '
                                    '(give --learned-prior, or leave --placement out)')
        return None
    if run.placement:
        net = load_placement(run.placement)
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


def world_init(path: str) -> dict[str, Any]:
    """The world checkpoint of --init, loaded; CheckpointError when it has no weights."""
    try:
        data = load_checkpoint(path, FORMAT_WORLD, required=('vae', 'sampling'))
    except CheckpointError as exc:
        raise CheckpointError(f'--init: {exc}') from exc
    if 'model' not in data and 'ema' not in data:
        raise CheckpointError(f'--init: {path} holds neither model nor ema weights')
    return data


def _world_vae(run: TrainRun, config: WorldConfig, init: dict[str, Any] | None,
               is_main: bool) -> MaskVAE:
    """The world stage's mask VAE: run.vae's, else init's."""
    if init is not None and not run.vae:
        return vae_from_state({'config': init['config'], 'state': init['vae']}, config.vae,
                              f'--init: {run.init}')
    if not run.vae:
        raise InvalidInputError('--vae: required for --stage world (unless --init gives one)')
    vae, _ = load_vae(run.vae, config.vae)
    if init is not None and is_main and not _same_weights(vae.state_dict(), init['vae']):
        print(f'note: --vae {run.vae} has other weights than the VAE of --init {run.init}; '
              f"the DiT starts from weights trained on the latter's latents", file=sys.stderr)
    return vae


def _resume(run: TrainRun, rec: Recipe) -> dict[str, Any] | None:
    """The checkpoint run.resume continues from (run.out, when it exists)."""
    if not (run.resume and Path(run.out).is_file()):
        return None
    resume = load_checkpoint(run.out, FORMAT_WORLD, required=('model', 'optimizer'))
    stored = resume.get('recipe')
    try:
        same = stored is not None and (Recipe.from_dict(stored)
                                       .with_('world', iters=rec.world.iters) == rec)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f'--resume: the recipe stored in the checkpoint does not read '
                          f'({exc})') from exc
    if not same:
        raise ConfigError(f'--resume: {run.out} was trained with another recipe (only '
                          f'--iters may change)')
    return resume


def _world_summary(run: TrainRun, rec: Recipe, res: WorldResult, held: int,
                   precision: str) -> dict[str, Any]:
    """The world stage's summary; 'say' (with --init): the start's held-out N-IoU against
    this run's, in words."""
    kept = [e for e in res.eval_history if e[0] == res.kept_step]
    last = (kept or res.eval_history or [(res.step, None, None)])[-1]
    summary = {'stage': 'world', 'recipe': rec.name, 'model': rec.model.model_name,
               'out': run.out, 'steps': res.step, 'precision': precision,
               'samples_per_s': round(res.samples_per_s, 1), 'seconds': round(res.seconds, 1),
               'held_out_n_iou': last[1], 'held_out_o_iou': last[2],
               'cp_gravity_n_iou': res.baseline_n_iou, 'kept_step': res.kept_step,
               'start_n_iou': None if res.start_eval is None else res.start_eval[0]}
    if res.start_eval is not None and last[1] is not None:
        gain = last[1] - res.start_eval[0]
        summary['say'] = (
            f'held-out N-IoU ({held} stows): start {res.start_eval[0]:.3f} -> this run (step '
            f'{last[0]}) {last[1]:.3f}, {gain:+.3f}: '
            + ('it beats its start' if gain > 0 else 'the start kept (no step beat it)'
               if last[0] == 0 else 'it does not beat its start'))
    return summary


def run_world(run: TrainRun, rec: Recipe, init: dict[str, Any] | None = None
              ) -> dict[str, Any] | None:
    """The world stage (a DDP rank of it under torchrun), from init (world_init) when given;
    rank 0's summary (None on the other ranks)."""
    info = distributed.setup(run.device)
    try:
        config = rec.model
        vae = _world_vae(run, config, init, info.is_main)
        placement = placement_for(run, config, init)
        samples = load_samples(run, config, rec)
        train, held = split_holdout(samples, rec.world.holdout, rec.seed,
                                    min_train=MIN_TRAIN_STOWS)
        if len(held) < rec.world.holdout and info.is_main:
            print(f'--holdout: {len(held)} held-out stows, not {rec.world.holdout}: of '
                  f'{len(samples)} usable stows at most 10 % (whole bins) are held out and '
                  f'at least {MIN_TRAIN_STOWS} are kept for training')
        t0 = time.perf_counter()
        stows = encode_samples(vae, train, placement=placement)
        precision = resolve_precision(run.precision.precision, run.device)
        if info.is_main:
            start = '' if rec.init is None else (f', from {rec.init.path} (step '
                                                  f'{rec.init.step})')
            print(f'{config.model_name} (recipe {rec.name}{start}): {len(train)} train / '
                  f'{len(held)} held-out stows encoded in {time.perf_counter() - t0:.1f} s; '
                  f'precision {precision.describe()}')
        start_prior = (placement_from_dict(init['placement'])
                       if init is not None and 'placement' in init and config.learned_prior
                       and run.placement else None)
        res = train_world(stows, held, rec, vae, device=run.device,
                          out=run.out if info.is_main else None, resume=_resume(run, rec),
                          init=None if init is None else init.get('model', init.get('ema')),
                          dist=info, progress=run.progress, placement=placement,
                          precision=precision, start_placement=start_prior)
        if not info.is_main:
            return None
        if run.export:
            export_checkpoint(load_checkpoint(run.out, FORMAT_WORLD, required=('ema',)),
                              run.export)
        save_curves(Path(run.out).with_suffix('.png'), res.loss_history, res.eval_history,
                    title=config.model_name, baseline=res.baseline_n_iou)
        return _world_summary(run, rec, res, len(held), precision.name)
    finally:
        distributed.cleanup(info)


def run_dlo(run: TrainRun, rec: Recipe) -> dict[str, Any]:
    """The DLO predictor's stage (train/dlo_train.py) with rec.dlo's settings; its summary
    ('say': the same in words)."""
    # One thread: the net is small and the 2 shared cores are oversubscribed otherwise.
    torch.set_num_threads(1)
    caches = open_caches(run.cache)
    samples = [s for cache in caches for s in tqdm(cache, total=len(cache), desc='load cache',
                                                   unit='ev', leave=False)]
    if run.max_stows is not None:
        samples = samples[:run.max_stows]
    if not samples:
        raise InvalidInputError(f'--cache: no samples in {[str(c.path) for c in caches]}')
    resolution = int(samples[0].pre_slots.shape[1])
    cfg, weights, extra = None, None, {}
    if run.init:
        start, encoder, state = start_from(run.init, run.vae, resolution)
        cfg, weights = start.cfg, start.net.state_dict()
        extra['init'] = asdict(InitFrom.of_file(run.init, start.meta.get('iters', 0)))
    else:
        encoder, state = mask_encoder(run.vae, resolution)
    result = train_dlo(samples, encoder, state, cfg=cfg, init=weights, iters=rec.dlo.iters,
                       batch_size=rec.dlo.batch_size, lr=rec.dlo.lr, seed=rec.seed,
                       device=run.device, progress=run.progress)
    out = Path(run.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(result.predictor.checkpoint(state, train_mae_m=result.train_mae_m,
                                                val_mae_m=result.val_mae_m, **extra), out)
    size_kb = out.stat().st_size / 1024
    start_text = f' (from {extra["init"]["path"]})' if extra else ''
    return {'stage': 'dlo', 'recipe': rec.name, 'out': run.out, 'n_train': result.n_train,
            'n_val': result.n_val, 'train_mae_m': round(result.train_mae_m, 5),
            'val_mae_m': round(result.val_mae_m, 5), 'seconds': round(result.seconds, 1),
            'say': f'dlo{start_text}: {result.n_train} train / {result.n_val} held-out '
                   f'events, MAE train {result.train_mae_m:.4f} m, held-out '
                   f'{result.val_mae_m:.4f} m, {result.seconds:.0f} s; wrote {out} '
                   f'({size_kb:.0f} KiB)'}


def train_stage(run: TrainRun, rec: Recipe, init: dict[str, Any] | None = None
                ) -> dict[str, Any] | None:
    """run.stage of rec (the world stage from init, world_init's); its summary (None on a
    world run's ranks other than 0)."""
    torch.set_num_threads(run.threads or auto_threads())
    if run.device == 'cuda' and not torch.cuda.is_available():
        raise InvalidInputError('--device: cuda requested but no CUDA device is available')
    stages = {'vae': run_vae, 'placement': run_placement, 'dlo': run_dlo}
    if run.stage == 'world':
        return run_world(run, rec, init)
    return stages[run.stage](run, rec)
