# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training recipes as data: the model, the data, every stage's optimisation settings and the
sampling config the shipped checkpoint carries. `forest train --recipe NAME` runs one stage of
a recipe; flags override single values; a checkpoint stores the recipe it was trained with,
and, for a run that starts from another checkpoint's weights (`forest train --init`), which
checkpoint that was.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
import hashlib
import os
from pathlib import Path
from typing import Any

from forest_model.errors import ConfigError
from forest_model.settings import check, setting
from forest_model.sim.bullet.cell import INDUCT_PX_PER_M as BULLET_INDUCT_PX_PER_M
from forest_model.world.config import WorldConfig, preset
from forest_model.world.sampling import PAPER_SAMPLING, SamplingConfig

__all__ = ['ABLATIONS', 'ABLATION_RECIPES', 'DataRecipe', 'DloRecipe', 'InitFrom',
           'PAPER_ARCHITECTURE', 'PlacementRecipe', 'RECIPES', 'RECIPE_GROUPS', 'RETIRED_FIELDS',
           'Recipe', 'VAERecipe', 'WorldRecipe', 'prior_free_sampling', 'recipe']

#: fields of earlier recipes that are gone (docs/experiments/2026-12-18-retired-knobs.md),
#: per stage, with the value that means what the code does now: a stored recipe carrying it
#: loads (the field dropped), any other value is refused.
RETIRED_FIELDS = {'world': {'cond_dropout': 0.0, 'mix_fraction': 0.0, 'weight_decay': 0.0},
                  'data': {'repeat': 1}}


@dataclass(frozen=True)
class DataRecipe:
    """Simulated training stows (`forest sim --events N --seed S --height H --engine E
    --world F` per seed), built into one sample cache."""

    seeds: tuple[int, ...] = (101, 102, 103, 104)
    events_per_seed: int = 2500
    height_px: int = 64
    #: the simulator's world family (forest_model/sim/family.py; bags/README.md).
    family: str = 'base'
    #: the simulator's engine (forest_model/sim/engines.py): pymunk or bullet.
    engine: str = 'pymunk'
    #: stage 1's induct camera scale for these bags (`forest build-dataset
    #: --induct-px-per-m`); None: stage 1's default (stage1.canonical.INDUCT_PX_PER_M, at
    #: which the pymunk world renders).
    induct_px_per_m: float | None = None


@dataclass(frozen=True)
class VAERecipe:
    """Mask VAE: Adam, linear warm-up then cosine decay to 5 % of lr; BCE + Dice + KL."""

    iters: int = 800
    batch_size: int = 48
    lr: float = 3e-3
    warmup: int = 50
    kl_weight: float = 1e-5


@dataclass(frozen=True)
class PlacementRecipe:
    """The learned placement prior (world/placement.py; WorldConfig.learned_prior): AdamW,
    one-cycle schedule, BCE + Dice on the new item's post-stow mask."""

    iters: int = 1500
    batch_size: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-4
    #: the one-cycle schedule's warm-up, as a fraction of iters.
    warmup_fraction: float = 0.05
    #: steps between held-out evaluations (the world stage's held-out stows).
    eval_every: int = 500
    #: PlacementConfig.project of the network trained: its mask is the item's own shape
    #: where the U-Net puts it (True), or the U-Net's mask at 0.5 (False: better on both
    #: worlds' validation with the induct station's item, 2026-12-24-induct-station.md);
    #: None: a fine-tune's start's, True from scratch.
    project: bool | None = None


@dataclass(frozen=True)
class WorldRecipe:
    """World model: AdamW without weight decay, linear warm-up then cosine decay to final_lr of
    lr, EMA weights."""

    iters: int = 8000
    #: stows per step over all processes (each of P processes takes batch_size / P).
    batch_size: int = 64
    lr: float = 2e-3
    warmup: int = 100
    #: the learning rate at the end of the cosine, as a fraction of lr.
    final_lr: float = 0.1
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    eval_every: int = setting(1000, 'steps between held-out evaluations and checkpoints '
                              '(0: at the end only)', low=0, metavar='N')
    holdout: int = setting(48, 'held-out stows (whole bins, train/data.split_holdout) of the '
                           'held-out evaluations', low=0, metavar='N')
    #: DDIM steps of each held-out evaluation (one sample).
    eval_steps: int = 25
    #: adaptation that never loses to its start: the held-out evaluations run at the served
    #: sampling (the checkpoint's, on the item read from the induct image, as foresight_node
    #: predicts), the start (`--init`, step 0) is evaluated too, and the EMA weights of the
    #: best held-out N-IoU are what the run returns and saves (the start's, when no step
    #: beats it). The `adapt` recipe's.
    keep_best: bool = False
    #: 0: iters steps. > 0: a wall-clock budget for the training loop (load, encoding and
    #: the held-out evaluations aside): at the end of the warm-up the step rate measured so
    #: far sets the steps to what fits (at most iters) and the cosine is fit to them; for a
    #: machine of unknown speed in a call of fixed length (the `paper-short` recipe's).
    seconds: float = 0.0

    def __post_init__(self):
        check(self, 'world.')


@dataclass(frozen=True)
class DloRecipe:
    """DLO predictor on ground-truth post masks (train/dlo_train.py)."""

    iters: int = 2000
    batch_size: int = 64
    #: peak learning rate of the one-cycle schedule (warm-up over the first 10 %, then
    #: cosine decay).
    lr: float = 1e-3


@dataclass(frozen=True)
class InitFrom:
    """The checkpoint whose weights a run started from (`forest train --init`)."""

    #: its file name (the directory is left out: it differs from machine to machine).
    path: str
    #: the training step it was saved at.
    step: int
    #: the first 16 hex digits of the file's SHA-256.
    sha256: str

    @classmethod
    def of_file(cls, path: str | os.PathLike, step: int) -> InitFrom:
        """The record of the checkpoint file at path, saved at step."""
        digest = hashlib.sha256()
        with open(path, 'rb') as fh:
            for block in iter(lambda: fh.read(1 << 20), b''):
                digest.update(block)
        return cls(path=Path(path).name, step=int(step), sha256=digest.hexdigest()[:16])


@dataclass(frozen=True)
class Recipe:
    """Everything that makes a checkpoint, apart from the code."""

    name: str
    model: WorldConfig
    data: DataRecipe = field(default_factory=DataRecipe)
    vae: VAERecipe = field(default_factory=VAERecipe)
    world: WorldRecipe = field(default_factory=WorldRecipe)
    dlo: DloRecipe = field(default_factory=DloRecipe)
    placement: PlacementRecipe = field(default_factory=PlacementRecipe)
    #: the sampling config written into the world checkpoint (its predict default).
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    #: DDP processes the world stage is meant to run on (torchrun --nproc-per-node).
    processes: int = 1
    seed: int = setting(0, 'random seed of the weights, the batches and the held-out split',
                        low=0, high=2**31 - 1, metavar='S')
    #: None: from scratch; else the checkpoint the world weights started from.
    init: InitFrom | None = None
    #: the new item the placement and world stages learn from (stage1.sample.ITEM_SOURCES):
    #: 'post', the post-stow mask canonicalized (the paper's proxy), or 'induct', the item
    #: read from the induct image, which foresight_node serves. The adapt recipe's: a cell's
    #: induct camera may see another face of the item than its bin camera (the bullet world's
    #: top-down one does; docs/experiments/2026-12-18-cell-adaptation.md).
    item: str = 'post'
    #: stows of further worlds, each simulated and built into a cache of its own; every
    #: stage trains on data's cache and these together (the two-world recipe's bullet stows).
    more_data: tuple[DataRecipe, ...] = ()
    #: '' trains from scratch; else a shipped world checkpoint (a file name in
    #: forest_model/checkpoints/) whose VAE is kept and whose placement prior and world
    #: model the placement and world stages fine-tune (`forest train --init`).
    start_world: str = ''
    #: the shipped DLO checkpoint the dlo stage fine-tunes ('' : from scratch).
    start_dlo: str = ''
    #: a shipped world checkpoint whose mask VAE the world stage trains on, the vae stage
    #: skipped (the world weights start from scratch): the ablation variants', so that they
    #: differ from the shipped model in their one switch only.
    start_vae: str = ''

    def __post_init__(self):
        check(self, f'recipe {self.name}: ')
        for stage in (self.vae, self.world, self.dlo, self.placement):
            for name in ('iters', 'batch_size'):
                if int(getattr(stage, name)) < 1:
                    raise ConfigError(f'recipe {self.name}: {type(stage).__name__}.{name} '
                                      f'must be >= 1, got {getattr(stage, name)}')
        if self.item not in ('post', 'induct'):
            raise ConfigError(f"recipe {self.name}: item must be 'post' or 'induct', got "
                              f'{self.item!r}')
        if self.world.batch_size % max(1, self.processes):
            raise ConfigError(f'recipe {self.name}: world batch {self.world.batch_size} does '
                              f'not divide over {self.processes} processes')

    def with_(self, stage: str | None = None, **changes: Any) -> Recipe:
        """A copy with fields of one stage (vae, world, dlo, placement, data) or of the recipe
        changed; None values are left as they are."""
        changes = {k: v for k, v in changes.items() if v is not None}
        if stage is None:
            return replace(self, **changes)
        return replace(self, **{stage: replace(getattr(self, stage), **changes)})

    def to_dict(self) -> dict[str, Any]:
        """Plain builtins (for weights_only checkpoints)."""
        out = asdict(self)
        out['model'] = self.model.to_dict()
        out['data']['seeds'] = list(self.data.seeds)
        out['more_data'] = [dict(d, seeds=list(d['seeds'])) for d in out['more_data']]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Recipe:
        parts = {'data': DataRecipe, 'vae': VAERecipe, 'world': WorldRecipe, 'dlo': DloRecipe,
                 'placement': PlacementRecipe}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'recipe: unknown fields {unknown}')
        data = dict(data)

        def drop_retired(stage: str, part: dict[str, Any]) -> dict[str, Any]:
            part = dict(part)
            for name, same in RETIRED_FIELDS[stage].items():
                if name in part and part.pop(name) != same:
                    raise ConfigError(f'recipe: {stage}.{name} is retired (only {same!r} '
                                      'remains, docs/experiments/2026-12-18-retired-knobs.md)')
            return part

        for stage in RETIRED_FIELDS:
            if stage in data:
                data[stage] = drop_retired(stage, data[stage])
        data['more_data'] = [drop_retired('data', d) for d in data.get('more_data', ())]
        data['model'] = WorldConfig.from_dict(data['model'])
        data['sampling'] = SamplingConfig.from_dict(data['sampling'])
        for name, kind in parts.items():
            if name in data:
                data[name] = kind(**data[name])
        if 'data' in data:
            data['data'] = replace(data['data'], seeds=tuple(data['data'].seeds))
        data['more_data'] = tuple(DataRecipe(**dict(d, seeds=tuple(d['seeds'])))
                                  for d in data.get('more_data', ()))
        if data.get('init') is not None:
            data['init'] = InitFrom(**data['init'])
        return cls(**data)


# The shipped checkpoint (forest_model/checkpoints/forest_cpu_j.pt, docs/model.md): 10,000
# simulated stows, the learned placement prior on both cores, then the world model on 2 DDP
# processes of one thread, about an hour end to end on a 2-core CPU. The sampling strengths
# and the keep thresholds were chosen on validation seed 6000 (docs/experiments/).
_CPU = Recipe(name='cpu', model=preset('cpu'), processes=2,
              sampling=SamplingConfig(steps=10, samples=16, direct_strength=0.4,
                                      sweep_strength=0.8, prior_decode=True, snap_iou=0.6,
                                      new_snap_iou=0.3))

#: the paper's architecture as written: no slot prior, no intent map, no residual prior,
#: epsilon prediction (and so no learned placement prior).
PAPER_ARCHITECTURE = {'prediction': 'epsilon', 'slot_prior': False, 'residual_prior': False,
                      'intent_map': False, 'learned_prior': False}


def prior_free_sampling(model: WorldConfig, sampling: SamplingConfig) -> SamplingConfig:
    """sampling fit for model: a model with neither slot prior nor residual prior has no
    prior to start SDEdit from or to decode against, so it samples from pure noise with plain
    decoding; other models keep sampling."""
    if model.slot_prior or model.residual_prior:
        return sampling
    return sampling.with_(direct_strength=1.0, sweep_strength=1.0, prior_decode=False)


RECIPES: dict[str, Recipe] = {
    'cpu': _CPU,
    # The paper's architecture as written (no slot prior, no intent map, no residual prior,
    # epsilon prediction) at the cpu recipe's size and budget, sampled at the paper's
    # protocol: the baseline the cpu recipe's deviations are measured against.
    'cpu-paper-arch': Recipe(
        name='cpu-paper-arch', processes=2, sampling=PAPER_SAMPLING,
        model=preset('cpu').with_(name='cpu-paper-arch', **PAPER_ARCHITECTURE)),
    # The cpu recipe at a quarter of its world-model budget, for the paper's variant and
    # ablation tables (`forest pipeline --recipe ablations --stages data,world`): every
    # variant (DI, SI, J w/o RGB, w/o Prop, w/o both, the paper's architecture) and a
    # FOREST-J reference are trained alike on the cpu recipe's data with the shipped mask VAE
    # (start_vae), 2000 world steps each (cpu: 8000), EMA
    # decay 0.995 so that the EMA averages about the last 200 steps as cpu's does about its
    # last 1000 of 8000. About 10 minutes per variant on a 2-core CPU. The new item's slot
    # prior is copy-paste + gravity, as in the variants of docs/results/paper_tables/
    # (trained before the learned placement prior); --learned-prior with --placement
    # trains a variant with it.
    'cpu-ablation': _CPU.with_(name='cpu-ablation', start_vae='forest_cpu_j.pt',
                               model=preset('cpu').with_(learned_prior=False))
                        .with_('world', iters=2000, ema_decay=0.995, eval_every=500),
    # The paper's model size for a GPU, trained like the cpu recipe for longer at a lower
    # learning rate (not yet trained by this project: the settings are a starting point).
    'paper': Recipe(
        name='paper', model=preset('paper'), processes=1,
        world=WorldRecipe(iters=100_000, batch_size=64, lr=1e-4, warmup=1000, eval_every=5000),
        vae=VAERecipe(iters=5000, batch_size=64, lr=2e-3)),
    # The paper recipe in one call of about 10 minutes on one GPU machine (sized for an H100
    # with 16 cores; not yet run by this project): 16 seeds x 600 stows at 128 px, 3000 VAE
    # steps, the world model's training loop for 240 s (as many of its 100,000 steps as fit
    # at the rate measured over the warm-up), the DLO predictor 2000 steps. `forest pipeline
    # --recipe paper-short --device cuda` (docs/design.md, "Training on a GPU").
    'paper-short': Recipe(
        name='paper-short', model=preset('paper'), processes=1,
        data=DataRecipe(seeds=tuple(range(201, 217)), events_per_seed=600, height_px=128),
        world=WorldRecipe(iters=100_000, batch_size=64, lr=1e-4, warmup=200, eval_every=0,
                          holdout=8, seconds=240.0),
        vae=VAERecipe(iters=3000, batch_size=64, lr=2e-3)),
    # Adapting a trained model to recordings of another workcell: `forest train --recipe adapt
    # --init CKPT` (the architecture, the VAE and the sampling config come from CKPT). The cpu
    # recipe's batch on one process, 1500 world steps (cpu: 8000) at a quarter of its peak
    # learning rate after a 50-step warm-up, EMA decay 0.995 so that the EMA averages about
    # the last 200 steps (cpu: 1000 of 8000), held-out evaluations every 500 steps; the DLO
    # predictor 500 steps at 3e-4 (cpu: 2000 at 1e-3); the placement prior (`--stage
    # placement --init CKPT`) 500 steps at 5e-4 (cpu: 1500 at 2e-3). A starting point, not
    # yet measured on recordings of a real cell.
    'adapt': _CPU.with_(name='adapt', processes=1, item='induct')
                 .with_('world', iters=1500, lr=5e-4, warmup=50, ema_decay=0.995,
                        eval_every=250, keep_best=True)
                 .with_('dlo', iters=500, lr=3e-4)
                 .with_('placement', iters=500, lr=5e-4),
    # One model for both stow worlds: the shipped model fine-tuned on its own 10,000 pymunk
    # stows and 3,000 stows of the 3D bullet world together (`forest pipeline --recipe
    # two-world`, about 45 minutes on a 2-core CPU after the cpu recipe's hour). The new item
    # from the induct image, as foresight_node serves it; 3000 world steps (cpu: 8000) at a
    # quarter of its peak learning rate after a 100-step warm-up, EMA decay 0.998 (about the
    # last 500 steps); the placement prior and the DLO predictor 1000 steps each at half their
    # cpu learning rates. Whether it replaces the start is decided on validation seeds of both
    # worlds (docs/experiments/2026-12-18-two-worlds.md).
    'two-world': _CPU.with_(name='two-world', item='induct', start_world='forest_cpu_j.pt',
                            start_dlo='dlo_cpu.pt',
                            more_data=(DataRecipe(seeds=(7601, 7602), events_per_seed=1500,
                                                  engine='bullet', family='randomized',
                                                  induct_px_per_m=BULLET_INDUCT_PX_PER_M),))
                     .with_('world', iters=3000, lr=5e-4, warmup=100, ema_decay=0.998,
                            eval_every=500)
                     .with_('dlo', iters=1000, lr=5e-4)
                     .with_('placement', iters=1000, lr=1e-3),
    # two-world with three times the bullet stows (46 % of the mix) and twice the placement
    # prior's steps: the induct station's model (docs/experiments/2026-12-24-induct-station.md)
    'both-worlds': _CPU.with_(name='both-worlds', item='induct', start_world='forest_cpu_j.pt',
                              start_dlo='dlo_cpu.pt',
                              more_data=(DataRecipe(seeds=tuple(range(7601, 7607)),
                                                    events_per_seed=1500, engine='bullet',
                                                    family='randomized',
                                                    induct_px_per_m=BULLET_INDUCT_PX_PER_M),))
                       .with_('world', iters=3000, lr=5e-4, warmup=100, ema_decay=0.998,
                              eval_every=500)
                       .with_('dlo', iters=1000, lr=5e-4)
                       .with_('placement', iters=2000, lr=1e-3, project=False),
}


#: The variants of the paper's tables (`forest paper-tables --variants`, trained by
#: `forest pipeline --recipe ablations`): name -> the model switches its recipe changes on
#: cpu-ablation (J: none, the reference trained alike).
ABLATIONS: dict[str, dict[str, Any]] = {
    'J': {}, 'DI': {'variant': 'DI'}, 'SI': {'variant': 'SI'}, 'J-noRGB': {'use_rgb': False},
    'J-noProp': {'use_props': False}, 'J-noRGB-noProp': {'use_rgb': False, 'use_props': False},
    'paper-arch': PAPER_ARCHITECTURE,
}
#: variant name -> its recipe.
ABLATION_RECIPES = {name: 'cpu-ablation' if not changes else f'cpu-ablation-{name}'
                    for name, changes in ABLATIONS.items()}
for _name, _changes in ABLATIONS.items():
    if _changes:
        _base = RECIPES['cpu-ablation']
        _model = _base.model.with_(**_changes)
        RECIPES[ABLATION_RECIPES[_name]] = _base.with_(
            name=ABLATION_RECIPES[_name], model=_model,
            sampling=prior_free_sampling(_model, _base.sampling))


#: names that stand for several recipes in `forest pipeline --recipe` (trained one after
#: the other into one work directory, their data shared).
RECIPE_GROUPS: dict[str, tuple[str, ...]] = {'ablations': tuple(ABLATION_RECIPES.values())}


def recipe(name: str) -> Recipe:
    """The named recipe; ConfigError naming the known ones otherwise."""
    if name not in RECIPES:
        raise ConfigError(f'recipe: expected one of {sorted(RECIPES)}, got {name!r}')
    return RECIPES[name]
