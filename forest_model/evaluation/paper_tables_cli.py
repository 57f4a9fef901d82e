# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest paper-tables`: the paper's tables and appendix figures, ours beside the paper's.

From the shipped FOREST-J and the variants `forest pipeline --recipe ablations` trains
(FOREST-DI, FOREST-SI, FOREST-J w/o RGB, w/o Prop, w/o both, the paper's architecture, and a
FOREST-J trained alike as their reference), on the same stows and at each protocol (paper:
one sample of 50 steps from pure noise, plain decoding; product: each checkpoint's sampling
config).
The tables and claims are listed in forest_model.evaluation.paper_tables.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import time

import torch

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.dlo import DloPredictor
from forest_model.errors import InvalidInputError
from forest_model.evaluation.paper_tables import SHIPPED, VARIANTS, compute, variant_file
from forest_model.evaluation.paper_tables_report import write
from forest_model.evaluation.samples import stage1_samples
from forest_model.settings import default_of
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.options import add_induct_arguments
from forest_model.train.recipes import ABLATION_RECIPES
from forest_model.world.model import WorldModel
from forest_model.world.sampling import PAPER_SAMPLING

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = __doc__.split('\n\n', 1)[0]
    parser.add_argument('--bags', nargs='+', required=True, metavar='BAG',
                        help='test bags (e.g. bags/sample_test bags/sample_chains)')
    parser.add_argument('--out', required=True, metavar='DIR',
                        help='output directory: README.md (tables, claims), metrics.json, PNGs')
    parser.add_argument('--variants', metavar='DIR',
                        help='the --work directory of `forest pipeline --recipe ablations` '
                             '(forest_<recipe>_j.pt, recipes '
                             f'{", ".join(ABLATION_RECIPES[n] for n in VARIANTS)}); missing '
                             'ones leave their columns empty')
    parser.add_argument('--checkpoint', default=str(default_world_model_path()),
                        help='the shipped FOREST-J (default: the packaged checkpoint)')
    parser.add_argument('--dlo', default=str(default_dlo_path()),
                        help='DLO predictor (default: the shipped one)')
    parser.add_argument('--protocol', choices=('both', 'paper', 'product'), default='both')
    parser.add_argument('--seed', type=int, default=0, help='sampling seed (default 0)')
    parser.add_argument('--cache', metavar='DIR', help='stage-1 cache (default DIR/cache)')
    parser.add_argument('--no-multistow', action='store_true', help='skip the rollouts')
    parser.add_argument('--max-events', type=int, metavar='N',
                        help='score only the first N usable stows (a quick look)')
    parser.add_argument('--resamples', type=int, default=2000,
                        help='bootstrap resamples of the claims (default 2000)')
    parser.add_argument('--threads', type=int, default=0, metavar='N',
                        help="torch CPU threads (default 0: torch's own choice)")
    add_induct_arguments(parser)


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    if args.threads:
        torch.set_num_threads(args.threads)
    models = {SHIPPED: WorldModel.load(args.checkpoint)}
    missing = []
    if args.variants:
        for name in VARIANTS:
            path = variant_file(Path(args.variants), name)
            if path is not None:
                models[name] = WorldModel.load(path)
            else:
                missing.append(name)
    if missing:
        print(f'paper-tables: no checkpoint for {", ".join(missing)} in {args.variants} '
              '(`forest pipeline --recipe ablations --stages data,world` trains them); their '
              'columns stay empty')
    resolutions = {m.resolution for m in models.values()}
    if len(resolutions) != 1:
        raise InvalidInputError(f'paper-tables: the checkpoints differ in resolution '
                                f'{sorted(resolutions)}')
    out_dir = Path(args.out)
    cache = Path(args.cache) if args.cache else out_dir / 'cache'
    samples = stage1_samples(
        args.bags, cache, Stage1Config(resolution=resolutions.pop(),
                                       induct_px_per_m=args.induct_px_per_m,
                                       induct_threshold=args.induct_threshold),
        max_slots=min(m.max_slots for m in models.values()),
        max_events=args.max_events).samples
    protocols = ('paper', 'product') if args.protocol == 'both' else (args.protocol,)
    dlo = DloPredictor.load(args.dlo) if args.dlo else None
    out = compute(samples, models, protocols=protocols, seed=args.seed, dlo=dlo,
                  multistow=not args.no_multistow, resamples=args.resamples)
    settings = {p: (PAPER_SAMPLING if p == 'paper' else models[SHIPPED].sampling)
                .with_(seed=args.seed).describe() + ('' if p == 'paper' else
                                                     " (each variant: its checkpoint's)")
                for p in protocols}
    command = 'forest paper-tables ' + ' '.join(
        [f'--bags {" ".join(str(b) for b in args.bags)}', f'--out {args.out}'] +
        ([f'--variants {args.variants}'] if args.variants else []) +
        ([f'--protocol {args.protocol}'] if args.protocol != 'both' else []) +
        ([f'--induct-px-per-m {args.induct_px_per_m:g}'] if args.induct_px_per_m else []) +
        ([f'--induct-threshold {args.induct_threshold:g}']
         if args.induct_threshold != default_of(Stage1Config, 'induct_threshold') else []) +
        ([f'--max-events {args.max_events}'] if args.max_events else []) +
        (['--no-multistow'] if args.no_multistow else []) +
        ([f'--seed {args.seed}'] if args.seed else []))
    files = write(out_dir, out, settings, command)
    for p in protocols:
        for r in out['claims'][p]:
            print(f'[{p}] {r["verdict"]:>15}: {r["claim"]}')
    print(f'wrote {len(files)} files into {out_dir} ({time.perf_counter() - t0:.0f} s)')
    return 0
