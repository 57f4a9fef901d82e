# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest train`: one stage of a training recipe (train/recipes.py): the mask VAE, the world
model (FOREST-J/DI/SI) or the DLO predictor (the stages: train/stages.py).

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
flag (--depth, --no-rgb, ...) that disagrees with CKPT is an error, except --learned-prior
and --no-learned-prior (the DiT weights fit either slot prior). The stored recipe names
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

from forest_model.errors import InvalidInputError
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import option_of, values_from
from forest_model.train.recipes import RECIPES, Recipe, WorldRecipe
from forest_model.train.stages import (
    MODEL_SETTINGS,
    STAGES,
    TRAIN_SAMPLING,
    Overrides,
    TrainRun,
    load_placement,
    train_stage,
    world_init,
)
from forest_model.train.stages import resolve_recipe as resolve
from forest_model.world.config import WorldConfig
from forest_model.world.precision import PrecisionSettings
from forest_model.world.sampling import SamplingConfig

__all__ = ['MODEL_SWITCHES', 'add_arguments', 'load_placement', 'resolve_recipe', 'run']

#: the model's on/off settings as switches: (the option that turns it on, the one that turns
#: it off).
MODEL_SWITCHES = {'use_rgb': (None, '--no-rgb'), 'use_props': (None, '--no-props'),
                  'residual_prior': (None, '--no-residual-prior'),
                  'slot_prior': (None, '--no-slot-prior'),
                  'intent_map': (None, '--no-intent-map'),
                  'learned_prior': ('--learned-prior', '--no-learned-prior')}
#: the world stage's settings the command line overrides.
WORLD_SETTINGS = ('eval_every', 'holdout')
RECIPE_S = "the recipe's"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split('\n', 2)[2]
    parser.add_argument('--stage', required=True, choices=STAGES,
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
    # the stage's own: --stage says which stage's field they set
    over.add_argument('--iters', type=int, help='optimizer steps of the stage')
    over.add_argument('--batch-size', type=int, help='masks (vae), stows (world, over all '
                      'processes) or events (dlo) per step')
    over.add_argument('--lr', type=float, help='peak learning rate; warm-up then cosine decay')
    add_arguments_of(over, Recipe, ('seed',), from_checkpoint=True, left_to=RECIPE_S)
    add_arguments_of(over, WorldRecipe, WORLD_SETTINGS, from_checkpoint=True, note='world:',
                     left_to=RECIPE_S)
    parser.add_argument('--max-stows', type=int, metavar='N',
                        help='train on the first N usable stows of the cache only (cache '
                             'order = bag order; for learning curves over the amount of data)')
    add_arguments_of(over, WorldConfig, MODEL_SETTINGS, from_checkpoint=True, note='model:',
                     switches=MODEL_SWITCHES, left_to=f'{RECIPE_S}; with --init, its own')
    add_arguments_of(over, SamplingConfig, TRAIN_SAMPLING, from_checkpoint=True,
                     note='world: stored in the checkpoint:', left_to=RECIPE_S)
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


def _overrides(args: argparse.Namespace) -> Overrides:
    """What the command line changes in the recipe."""
    model = values_from(args, WorldConfig, MODEL_SETTINGS)
    return Overrides(model=model, sampling=values_from(args, SamplingConfig, TRAIN_SAMPLING),
                     recipe=values_from(args, Recipe, ('seed',)),
                     world=values_from(args, WorldRecipe, WORLD_SETTINGS),
                     stage={'iters': args.iters, 'batch_size': args.batch_size, 'lr': args.lr},
                     options={name: option_of(name, value, switches=MODEL_SWITCHES)
                              for name, value in model.items()})


def resolve_recipe(args: argparse.Namespace, init: dict | None = None) -> Recipe:
    """The recipe named by --recipe with the command line's overrides applied
    (stages.resolve_recipe; init: the loaded world checkpoint of --init)."""
    return resolve(args.recipe, args.stage, _overrides(args), init, args.init)


def run(args: argparse.Namespace) -> int:
    for name in ('iters', 'batch_size'):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise InvalidInputError(f'--{name.replace("_", "-")}: must be positive, got {value}')
    train = TrainRun(stage=args.stage, cache=tuple(args.cache), out=args.out, vae=args.vae,
                     placement=args.placement, init=args.init, max_stows=args.max_stows,
                     resume=args.resume, export=args.export, device=args.device,
                     precision=PrecisionSettings(**values_from(args, PrecisionSettings)),
                     threads=args.threads, progress=not args.no_progress)
    init = world_init(args.init) if args.init and args.stage == 'world' else None
    summary = train_stage(train, resolve_recipe(args, init), init)
    if summary is not None:           # a world run's rank 0, every other stage
        if 'say' in summary:
            print(summary.pop('say'))
        print(json.dumps(summary))
    return 0
