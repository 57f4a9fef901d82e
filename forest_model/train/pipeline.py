# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A recipe's stages in order, from nothing to the checkpoints: `forest pipeline`.

The recipe (train/recipes.py) is the data: its seeds are simulated (`forest sim`, the seeds
side by side), stage 1 builds the sample cache (`forest build-dataset`), then `forest train`
runs the mask VAE, the learned placement prior (for a model with ``learned_prior``), the
world model on the recipe's DDP processes (torchrun, one thread each) and the DLO predictor.
Each step is the command a person would type, so a run can be repeated step by step; the
recipe ``cpu`` writes the shipped files, any other recipe writes into the work directory.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
import shutil
import subprocess
import sys

from tqdm import tqdm

from forest_model.checkpoints import default_world_model_path
from forest_model.errors import ConfigError, InvalidInputError
from forest_model.train.recipes import RECIPES, Recipe, recipe

__all__ = ['STAGES', 'Step', 'add_arguments', 'plan', 'run', 'run_plan']

#: The stages in the order they run.
STAGES = ('data', 'vae', 'placement', 'world', 'dlo')


@dataclass(frozen=True)
class Step:
    """One stage: commands run side by side, then files copied (source, destination)."""

    stage: str
    commands: tuple[tuple[str, ...], ...]
    copies: tuple[tuple[Path, Path], ...] = field(default=())


def _bin(name: str) -> str:
    """An executable of this environment (the venv's forest, torchrun)."""
    return str(Path(sys.executable).with_name(name))


def plan(rec: Recipe, work: Path, *, dest: Path | None = None,
         stages: Sequence[str] = STAGES, world_args: Sequence[str] = ()) -> list[Step]:
    """The steps of the recipe's stages (in STAGES order) into work.

    :param dest: where the world and DLO files go; default: the shipped checkpoints'
        directory for the recipe ``cpu``, work otherwise.
    :param world_args: extra `forest train --stage world` options (e.g. a smoke run's).
    """
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise ConfigError(f'stages: expected some of {STAGES}, got {unknown}')
    work = Path(work)
    if dest is None:
        dest = default_world_model_path().parent if rec.name == 'cpu' else work
    world_file = 'forest_cpu_j' if rec.name == 'cpu' else f'forest_{rec.name}_j'
    dlo_file = 'dlo_cpu' if rec.name == 'cpu' else f'dlo_{rec.name}'
    forest = _bin('forest')
    shipped = default_world_model_path().parent
    datasets = (rec.data, *rec.more_data)
    caches = [work / ('cache' if i == 0 else f'cache_{i}') for i in range(len(datasets))]
    common = ('--recipe', rec.name, '--cache', *map(str, caches), '--threads', '1',
              '--no-progress')
    sims, builds = [], []
    for d, cache in zip(datasets, caches):
        bags = [work / f'bag_{seed}' for seed in d.seeds]
        sims += [(forest, 'sim', '--events', str(d.events_per_seed), '--seed', str(seed),
                  '--height', str(d.height_px), '--engine', d.engine, '--world', d.family,
                  '--out', str(bag), '--no-progress')
                 for seed, bag in zip(d.seeds, bags) if not bag.exists()]
        induct = () if d.induct_px_per_m is None else ('--induct-px-per-m',
                                                         f'{d.induct_px_per_m:g}')
        builds.append((forest, 'build-dataset', *map(str, bags), '--out', str(cache), *induct,
                       '--workers', '2'))
    # fine-tuning (start_world): the VAE is the start's, placement and world begin from it
    start = () if not rec.start_world else ('--init', str(shipped / rec.start_world))
    vae = () if rec.start_world else ('--vae', str(work / 'vae.pt'))
    dlo_from = (('--init', str(shipped / rec.start_dlo)) if rec.start_dlo
                else ('--vae', str(work / 'vae.pt')))
    steps = {
        # a bag already in work is kept (a run can be resumed); the sims run side by side
        'data': [Step('data', tuple(sims)), *(Step('data', (b,)) for b in builds)],
        'vae': [] if rec.start_world else [
            Step('vae', ((forest, 'train', '--stage', 'vae', *common, '--out',
                          str(work / 'vae.pt')),),
                 ((work / 'vae.png', dest / f'{world_file}_vae_curve.png'),))],
        'placement': [Step('placement', ((forest, 'train', '--stage', 'placement', '--recipe',
                                          rec.name, '--cache', *map(str, caches), '--threads',
                                          '0', '--no-progress', *start, '--out',
                                          str(work / 'placement.pt')),),
                           ((work / 'placement.png',
                             dest / f'{world_file}_placement_curve.png'),))]
        if rec.model.learned_prior else [],
        'world': [Step('world', ((_bin('torchrun'), '--standalone', '--nproc-per-node',
                                  str(rec.processes), '-m', 'forest_model.cli', 'train',
                                  '--stage', 'world', *common, *vae, *start,
                                  *(('--placement', str(work / 'placement.pt'))
                                    if rec.model.learned_prior else ()),
                                  '--out', str(work / 'world.pt'), '--export',
                                  str(dest / f'{world_file}.pt'), *world_args),),
                       ((work / 'world.png', dest / f'{world_file}_curves.png'),))],
        'dlo': [Step('dlo', ((forest, 'train', '--stage', 'dlo', *common, *dlo_from,
                              '--out', str(dest / f'{dlo_file}.pt')),))],
    }
    return [step for stage in STAGES if stage in stages for step in steps[stage]]


def run_plan(steps: Sequence[Step], *, progress: bool = True) -> None:
    """Run the steps in order (the commands of one step side by side); a failing command
    stops the run with InvalidInputError naming it."""
    for path in {Path(a).parent for s in steps for c in s.commands for a in c
                 if a.endswith('.pt')}:
        path.mkdir(parents=True, exist_ok=True)
    for step in tqdm(steps, desc='forest pipeline', unit='step', disable=not progress):
        procs = [subprocess.Popen(list(cmd)) for cmd in step.commands]
        codes = [p.wait() for p in procs]
        for cmd, code in zip(step.commands, codes):
            if code != 0:
                raise InvalidInputError(f'{step.stage}: `{" ".join(cmd)}` exited with {code}')
        for src, dst in step.copies:
            if src.is_file() and src.resolve() != dst.resolve():
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Run a training recipe's stages in order, from simulated stows to the checkpoints "
        '(the recipe cpu rewrites the shipped files in forest_model/checkpoints/; any other '
        'recipe writes forest_<recipe>_j.pt and dlo_<recipe>.pt into --work). Each step is '
        'printed as the command it runs. About 50 minutes for cpu on a 2-core CPU.')
    parser.add_argument('--recipe', default='cpu', choices=sorted(RECIPES),
                        help='the recipe (forest_model/train/recipes.py; default cpu)')
    parser.add_argument('--work', default='/tmp/forest_ckpt', metavar='DIR',
                        help='bags, cache and stage checkpoints (default /tmp/forest_ckpt)')
    parser.add_argument('--stages', default=','.join(STAGES), metavar='LIST',
                        help=f'comma-separated, of {", ".join(STAGES)} (default: all, in '
                             'that order; later stages read what earlier ones wrote in --work)')
    parser.add_argument('--world-arg', action='append', default=[], metavar='ARG',
                        help='one more `forest train --stage world` option, repeatable (e.g. '
                             '--world-arg=--iters --world-arg=100 for a smoke run)')
    parser.add_argument('--dry-run', action='store_true', help='print the steps, run nothing')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(args: argparse.Namespace) -> int:
    stages = [s for s in args.stages.split(',') if s]
    if not stages:
        raise InvalidInputError('--stages: none given')
    steps = plan(recipe(args.recipe), Path(args.work), stages=stages,
                 world_args=args.world_arg)
    for step in steps:
        for cmd in step.commands:
            print(f'[{step.stage}] {" ".join(cmd)}', flush=True)
    if not args.dry_run:
        run_plan(steps, progress=not args.no_progress)
    return 0
