# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest adapt RECORDINGS... --out DIR`: fine-tune the shipped model on a cell's own
recordings and say whether to switch to it (evaluation/adapt.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import shutil

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.errors import InvalidInputError
from forest_model.evaluation import adapt
from forest_model.evaluation.samples import finite_json
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.options import add_induct_arguments
from forest_model.train.pipeline import run_plan
from forest_model.world.checkpoint import FORMAT_WORLD, load_checkpoint
from forest_model.world.model import WorldModel

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Adapt a model to a cell from the cell's own recordings (foresight_node's record_path "
        "bags, or any stow bags): stage 1 with the cell's induct camera, a held-out test "
        'split of whole bins, the placement, world and DLO stages of `forest train --recipe '
        'adapt` from the start checkpoints (the world stage keeps its best weights on its own '
        "validation bins, the start's included), then the start, the adapted model and "
        'copy-paste + gravity on the test split at the product protocol. Writes DIR/world.pt '
        '(what foresight_node loads), DIR/dlo.pt, DIR/report.md with the verdict and '
        'DIR/adapt.json.')
    parser.add_argument('recordings', nargs='+', metavar='RECORDING',
                        help='MCAP bags (directories or .mcap files) of the cell')
    parser.add_argument('--out', required=True, metavar='DIR', help='output directory')
    parser.add_argument('--init', default=str(default_world_model_path()), metavar='CKPT',
                        help='the world model to start from (default: the shipped one)')
    parser.add_argument('--dlo-init', default=str(default_dlo_path()), metavar='CKPT',
                        help="the DLO predictor to start from (default: the shipped one; "
                             "'off': no DLO stage)")
    add_induct_arguments(parser)
    parser.add_argument('--cache', metavar='DIR', help="stage 1's cache of the recordings "
                        '(default DIR/cache; reused when its inputs match, e.g. over the '
                        'points of an adaptation curve)')
    parser.add_argument('--test-fraction', type=float, default=0.2,
                        help='share of the stows (whole bins) held out for the verdict '
                             '(default 0.2)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the split (default 0)')
    parser.add_argument('--max-stows', type=int, metavar='N',
                        help='train on the first N training stows only (an adaptation curve)')
    parser.add_argument('--stages', default='placement,world,dlo', metavar='LIST',
                        help='comma-separated, of placement, world, dlo (default: all; '
                             "without placement the world model keeps the start's prior)")
    parser.add_argument('--world-arg', action='append', default=[], metavar='ARG',
                        help='one more `forest train --stage world` option, repeatable')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    start = WorldModel.load(args.init)
    config = Stage1Config(resolution=start.resolution, induct_px_per_m=args.induct_px_per_m,
                          induct_threshold=args.induct_threshold)
    cache = adapt.stage1(args.recordings, Path(args.cache) if args.cache else out / 'cache',
                         config, progress=progress)
    if len(cache) == 0:
        raise InvalidInputError(f'recordings: stage 1 kept no stow of {args.recordings}')
    split = adapt.split_bins([s.bin_id for s in cache], args.test_fraction, args.seed)
    train_idx = split.train
    if args.max_stows is not None:
        if args.max_stows < 1:
            raise InvalidInputError(f'--max-stows: expected >= 1, got {args.max_stows}')
        train_idx = train_idx[:args.max_stows]
    train, test = adapt.write_splits(cache, out, adapt.Split(train_idx, split.test))
    print(f'forest adapt: {len(cache)} usable stows; {len(train)} to train on, {len(test)} '
          f"held out ({args.test_fraction:g} of the bins' stows, seed {args.seed})",
          flush=True)
    dlo_start = None if args.dlo_init == 'off' else Path(args.dlo_init)
    stages = [s for s in args.stages.split(',') if s]
    unknown = sorted(set(stages) - {'placement', 'world', 'dlo'})
    if unknown or 'world' not in stages:
        raise InvalidInputError(f'--stages: some of placement, world, dlo with world, got '
                                f'{args.stages!r}')
    steps = adapt.plan_adapt(out, out / 'train_cache', Path(args.init), dlo_start,
                             len(train), stages=stages, world_args=args.world_arg,
                             progress=progress)
    for step in steps:
        for cmd in step.commands:
            print(f'[{step.stage}] {" ".join(cmd)}', flush=True)
    run_plan(steps, progress=progress)
    adapted = WorldModel.load(out / 'world_adapted.pt')
    kept_step = int(_history(out / 'world_full.pt').get('kept_step', -1))
    comparison = adapt.compare(test, {'start': start, 'adapted': adapted}, progress=progress)
    verdict, why = adapt.decide(comparison, kept_start=kept_step == 0)
    serve = {'world.pt': out / 'world_adapted.pt' if verdict == 'switch' else Path(args.init)}
    if dlo_start is not None and 'dlo' in stages:
        serve['dlo.pt'] = out / 'dlo_adapted.pt' if verdict == 'switch' else dlo_start
    for name, src in serve.items():
        shutil.copyfile(src, out / name)
    counts = cache.index['counts']
    summary = {'events': int(counts['events']), 'kept': int(counts['kept'])}
    result = {'recordings': [str(r) for r in args.recordings], 'out': str(out),
              'start': str(args.init), 'adapted': str(out / 'world_adapted.pt'),
              'serve': str(out / 'world.pt'),
              'serve_is': 'the adapted model' if verdict == 'switch' else 'the start',
              'dlo': str(out / 'dlo.pt') if dlo_start is not None and 'dlo' in stages
              else None,
              'seed': args.seed, 'train_stows': len(train), 'test_stows': len(test),
              'kept_step': kept_step, 'sampling': adapted.sampling.describe(),
              'stage1': {**summary, 'induct_px_per_m': args.induct_px_per_m},
              'comparison': comparison, 'verdict': verdict, 'why': why,
              'curves': [str(p) for p in (out / 'world_full.png', out / 'placement.png')
                         if p.is_file()]}
    (out / 'adapt.json').write_text(json.dumps(finite_json(result), indent=1))
    adapt.write_report(out / 'report.md', result)
    print(f'verdict: {verdict} ({why}); {out / "report.md"}')
    return 0


def _history(path: Path) -> dict:
    return load_checkpoint(path, FORMAT_WORLD).get('history', {})

