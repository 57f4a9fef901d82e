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

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.evaluation.paper_tables import VARIANTS
from forest_model.evaluation.paper_tables_eval import PaperTablesConfig, paper_tables
from forest_model.settings import default_of
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.options import add_induct_arguments
from forest_model.train.recipes import ABLATION_RECIPES

__all__ = ['add_arguments', 'config_of', 'run']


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


def _command(args: argparse.Namespace) -> str:
    return 'forest paper-tables ' + ' '.join(
        [f'--bags {" ".join(str(b) for b in args.bags)}', f'--out {args.out}'] +
        ([f'--variants {args.variants}'] if args.variants else []) +
        ([f'--protocol {args.protocol}'] if args.protocol != 'both' else []) +
        ([f'--induct-px-per-m {args.induct_px_per_m:g}'] if args.induct_px_per_m else []) +
        ([f'--induct-threshold {args.induct_threshold:g}']
         if args.induct_threshold != default_of(Stage1Config, 'induct_threshold') else []) +
        ([f'--item-views {args.item_views}']
         if args.item_views != default_of(Stage1Config, 'item_views') else []) +
        ([f'--max-events {args.max_events}'] if args.max_events else []) +
        (['--no-multistow'] if args.no_multistow else []) +
        ([f'--seed {args.seed}'] if args.seed else []))


def config_of(args: argparse.Namespace) -> PaperTablesConfig:
    """The run the command line asks for."""
    return PaperTablesConfig(
        bags=tuple(args.bags), out=Path(args.out), checkpoint=args.checkpoint,
        variants=args.variants, dlo=args.dlo or None, protocol=args.protocol, seed=args.seed,
        cache=args.cache, multistow=not args.no_multistow, max_events=args.max_events,
        resamples=args.resamples, threads=args.threads,
        induct_px_per_m=args.induct_px_per_m, induct_threshold=args.induct_threshold,
        item_views=args.item_views, command=_command(args))


def run(args: argparse.Namespace) -> int:
    cfg = config_of(args)
    tables = paper_tables(cfg)
    for p, claims in tables.claims.items():
        for r in claims:
            print(f'[{p}] {r["verdict"]:>15}: {r["claim"]}')
    print(f'wrote {len(tables.files)} files into {cfg.out} ({tables.seconds:.0f} s)')
    return 0
