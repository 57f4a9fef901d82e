# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest adapt RECORDINGS... --out DIR`: fine-tune the shipped model on a cell's own
recordings and say whether to switch to it (evaluation/adapt.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.evaluation.adapt import AdaptConfig, adapt_cell
from forest_model.stage1.options import add_induct_arguments

__all__ = ['add_arguments', 'config_of', 'run']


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


def config_of(args: argparse.Namespace) -> AdaptConfig:
    """The run the command line asks for."""
    return AdaptConfig(
        recordings=tuple(args.recordings), out=Path(args.out), init=args.init,
        dlo_init=None if args.dlo_init == 'off' else args.dlo_init,
        induct_px_per_m=args.induct_px_per_m, induct_threshold=args.induct_threshold,
        item_views=args.item_views, cache=args.cache, test_fraction=args.test_fraction,
        seed=args.seed,
        max_stows=args.max_stows, stages=args.stages, world_args=tuple(args.world_arg),
        progress=not args.no_progress)


def run(args: argparse.Namespace) -> int:
    cfg = config_of(args)
    result = adapt_cell(cfg)
    print(f'verdict: {result["verdict"]} ({result["why"]}); {cfg.out / "report.md"}')
    return 0
