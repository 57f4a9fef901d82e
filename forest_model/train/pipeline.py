# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A recipe's stages in order, from nothing to the checkpoints: `forest pipeline`.

The recipe (train/recipes.py) is the data: its seeds are simulated (`forest sim`, the seeds
side by side), stage 1 builds the sample cache (`forest build-dataset`), then `forest train`
runs the mask VAE, the learned placement prior (for a model with ``learned_prior``), the
world model on the recipe's DDP processes (torchrun, one thread each) and the DLO predictor.
Each step is the command a person would type, so a run can be repeated step by step; the
recipes of SHIPPED_RECIPES write the shipped files (``cpu`` the pymunk model, which
``both-worlds`` starts from: the default model), any other recipe writes into the work
directory.
Several recipes (or a group of them, RECIPE_GROUPS: ``ablations``) run one after the other
in one work directory, sharing the bags and caches of the data they have in common. The
work directory's pipeline.md records every step's commands and seconds as the run goes.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
import shutil
import subprocess
import sys
import time

from tqdm import tqdm

from forest_model.checkpoints import default_world_model_path
from forest_model.errors import ConfigError, InvalidInputError
from forest_model.train.recipes import RECIPE_GROUPS, RECIPES, Recipe, recipe

__all__ = ['STAGES', 'Step', 'add_arguments', 'plan', 'recipes_named', 'run', 'run_plan']

#: The stages in the order they run.
STAGES = ('data', 'vae', 'placement', 'world', 'dlo')


@dataclass(frozen=True)
class Step:
    """One stage: commands run side by side, then files copied (source, destination)."""

    stage: str
    commands: tuple[tuple[str, ...], ...]
    copies: tuple[tuple[Path, Path], ...] = field(default=())


def _bin(name: str, module: str) -> tuple[str, ...]:
    """An executable of this environment (the venv's forest, torchrun), or python -m module
    where it has none (a bare python with this source tree on PYTHONPATH)."""
    script = Path(sys.executable).with_name(name)
    return (str(script),) if script.is_file() else (sys.executable, '-m', module)


def recipes_named(names: Sequence[str]) -> list[Recipe]:
    """The recipes of names, a group (RECIPE_GROUPS) standing for its members, in order and
    each once; ConfigError naming the known ones for an unknown name."""
    out: list[str] = []
    for name in names:
        for member in RECIPE_GROUPS.get(name, (name,)):
            if member not in out:
                out.append(member)
    return [recipe(name) for name in out]


#: The recipes whose files are shipped, in the order that makes them: ``cpu`` (pymunk
#: alone, forest_cpu_j.pt), then ``both-worlds`` (fine-tuned from it on both engines' stows,
#: the default model).
SHIPPED_RECIPES = ('cpu', 'both-worlds')


def plan(rec: Recipe, work: Path, *, dest: Path | None = None,
         stages: Sequence[str] = STAGES, world_args: Sequence[str] = (),
         device: str = 'cpu') -> list[Step]:
    """The steps of the recipe's stages (in STAGES order) into work.

    :param dest: where the world and DLO files go; default: the shipped checkpoints'
        directory for the recipes of SHIPPED_RECIPES, work otherwise.
    :param world_args: extra `forest train --stage world` options (e.g. a smoke run's).
    :param device: the training stages' device (cpu: one torch thread per DDP process;
        cuda: torch's own threads).
    """
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise ConfigError(f'stages: expected some of {STAGES}, got {unknown}')
    work = Path(work)
    if dest is None:
        dest = default_world_model_path().parent if rec.name in SHIPPED_RECIPES else work
    world_file = 'forest_cpu_j' if rec.name == 'cpu' else f'forest_{rec.name}_j'
    dlo_file = 'dlo_cpu' if rec.name == 'cpu' else f'dlo_{rec.name}'
    forest = _bin('forest', 'forest_model.cli')
    torchrun = _bin('torchrun', 'torch.distributed.run')
    shipped = default_world_model_path().parent
    datasets = (rec.data, *rec.more_data)
    caches = [work / ('cache' if i == 0 else f'cache_{i}') for i in range(len(datasets))]
    threads = ('--threads', '1') if device == 'cpu' else ()
    common = ('--recipe', rec.name, '--cache', *map(str, caches), *threads, '--device', device,
              '--no-progress')
    sims, builds = [], []
    for d, cache in zip(datasets, caches):
        bags = [work / f'bag_{seed}' for seed in d.seeds]
        sims += [(*forest, 'sim', '--events', str(d.events_per_seed), '--seed', str(seed),
                  '--height', str(d.height_px), '--engine', d.engine, '--world', d.family,
                  '--out', str(bag), '--no-progress')
                 for seed, bag in zip(d.seeds, bags) if not bag.exists()]
        induct = () if d.induct_px_per_m is None else ('--induct-px-per-m',
                                                         f'{d.induct_px_per_m:g}')
        # build-dataset itself reuses a cache whose bags and stage-1 config are unchanged
        builds.append((*forest, 'build-dataset', *map(str, bags), '--out', str(cache),
                       *induct, '--resolution', str(rec.model.resolution), '--workers', '2'))
    # fine-tuning (start_world): the VAE is the start's, placement and world begin from it;
    # start_vae: the VAE is that checkpoint's, the world model trains from scratch
    start = () if not rec.start_world else ('--init', str(shipped / rec.start_world))
    own_vae = not (rec.start_world or rec.start_vae)
    vae_file = (shipped / rec.start_world if rec.start_world else
                shipped / rec.start_vae if rec.start_vae else work / 'vae.pt')
    vae = () if rec.start_world else ('--vae', str(vae_file))     # --init carries it
    dlo_from = (('--init', str(shipped / rec.start_dlo)) if rec.start_dlo
                else ('--vae', str(vae_file)))
    steps = {
        # a bag already in work is kept (a run can be resumed); the sims run side by side
        'data': [Step('data', tuple(sims)), *(Step('data', (b,)) for b in builds)],
        'vae': [] if not own_vae else [
            Step('vae', ((*forest, 'train', '--stage', 'vae', *common, '--out',
                          str(work / 'vae.pt')),),
                 ((work / 'vae.png', dest / f'{world_file}_vae_curve.png'),))],
        'placement': [Step('placement', ((*forest, 'train', '--stage', 'placement', '--recipe',
                                          rec.name, '--cache', *map(str, caches), '--device',
                                          device, '--no-progress', *start, '--out',
                                          str(work / 'placement.pt')),),
                           ((work / 'placement.png',
                             dest / f'{world_file}_placement_curve.png'),))]
        if rec.model.learned_prior else [],
        'world': [Step('world', ((*torchrun, '--standalone', '--nproc-per-node',
                                  str(rec.processes), '-m', 'forest_model.cli', 'train',
                                  '--stage', 'world', *common, *vae, *start,
                                  *(('--placement', str(work / 'placement.pt'))
                                    if rec.model.learned_prior else ()),
                                  '--out', str(work / 'world.pt'), '--export',
                                  str(dest / f'{world_file}.pt'), *world_args),),
                       ((work / 'world.png', dest / f'{world_file}_curves.png'),))],
        'dlo': [Step('dlo', ((*forest, 'train', '--stage', 'dlo', *common, *dlo_from,
                              '--out', str(dest / f'{dlo_file}.pt')),))],
    }
    return [step for stage in STAGES if stage in stages for step in steps[stage]]


def run_plan(steps: Sequence[Step], *, progress: bool = True, log: Path | None = None,
             title: str = 'forest pipeline') -> None:
    """Run the steps in order (the commands of one step side by side); a failing command
    stops the run with InvalidInputError naming it. log: a markdown file that gets one row
    per step (stage, seconds, status, commands) as each ends, so that a run cut short still
    says what it did."""
    for path in {Path(a).parent for s in steps for c in s.commands for a in c
                 if a.endswith('.pt')}:
        path.mkdir(parents=True, exist_ok=True)
    if log is not None:
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, 'a') as fh:
            fh.write(f'\n## {title}\n\n| stage | seconds | status | commands |\n'
                     '|---|---:|---|---|\n')
    for step in tqdm(steps, desc=title, unit='step', disable=not progress):
        t0 = time.monotonic()
        procs = [subprocess.Popen(list(cmd)) for cmd in step.commands]
        codes = [p.wait() for p in procs]
        failed = [(cmd, code) for cmd, code in zip(step.commands, codes) if code != 0]
        if log is not None:
            status = f'exit {failed[0][1]}' if failed else 'done'
            cmds = '<br>'.join(f'`{" ".join(c)}`' for c in step.commands) or '(nothing to do)'
            with open(log, 'a') as fh:
                fh.write(f'| {step.stage} | {time.monotonic() - t0:.0f} | {status} | {cmds} |\n')
        for cmd, code in failed:
            raise InvalidInputError(f'{step.stage}: `{" ".join(cmd)}` exited with {code}')
        for src, dst in step.copies:
            if src.is_file() and src.resolve() != dst.resolve():
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Run training recipes' stages in order, from simulated stows to the checkpoints "
        '(the recipes cpu and both-worlds rewrite the shipped files in '
        'forest_model/checkpoints/, the default model being both-worlds, fine-tuned from '
        "cpu's; any other recipe writes forest_<recipe>_j.pt and dlo_<recipe>.pt into --work). "
        'Each step is printed as the command it runs, and WORK/pipeline.md records its '
        'seconds. About 50 minutes for cpu and 30 for both-worlds on a 2-core CPU.')
    groups = ', '.join(f'{k} = {" ".join(v)}' for k, v in RECIPE_GROUPS.items())
    parser.add_argument('--recipe', nargs='+', default=list(SHIPPED_RECIPES), metavar='NAME',
                        choices=sorted(RECIPES) + sorted(RECIPE_GROUPS),
                        help='the recipes (forest_model/train/recipes.py; default cpu '
                             'both-worlds: the shipped files), run '
                             f'one after the other in --work; a group stands for several '
                             f'({groups}). Choices: {", ".join(sorted(RECIPES))}')
    parser.add_argument('--work', default='/tmp/forest_ckpt', metavar='DIR',
                        help='bags, cache and stage checkpoints (default /tmp/forest_ckpt); a '
                             'bag already there is kept, a cache rebuilt only when its bags or '
                             'stage-1 settings changed')
    parser.add_argument('--stages', default=','.join(STAGES), metavar='LIST',
                        help=f'comma-separated, of {", ".join(STAGES)} (default: all, in '
                             'that order; later stages read what earlier ones wrote in --work)')
    parser.add_argument('--device', default='cpu', choices=('cpu', 'cuda'),
                        help='where the training stages run (default cpu)')
    parser.add_argument('--world-arg', action='append', default=[], metavar='ARG',
                        help='one more `forest train --stage world` option, repeatable (e.g. '
                             '--world-arg=--iters --world-arg=100 for a smoke run)')
    parser.add_argument('--dry-run', action='store_true', help='print the steps, run nothing')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(args: argparse.Namespace) -> int:
    stages = [s for s in args.stages.split(',') if s]
    if not stages:
        raise InvalidInputError('--stages: none given')
    work = Path(args.work)
    for rec in recipes_named(args.recipe):
        steps = plan(rec, work, stages=stages, world_args=args.world_arg, device=args.device)
        for step in steps:
            for cmd in step.commands:
                print(f'[{rec.name} {step.stage}] {" ".join(cmd)}', flush=True)
        if not args.dry_run:
            run_plan(steps, progress=not args.no_progress, log=work / 'pipeline.md',
                     title=f'recipe {rec.name} ({", ".join(stages)}, --device {args.device})')
    return 0
