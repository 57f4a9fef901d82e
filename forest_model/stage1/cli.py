# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest build-dataset`: stage 1 over bags into a slot-aligned sample cache."""

from __future__ import annotations

import argparse

from forest_model.stage1.build import Stage1Config
from forest_model.stage1.dataset import build_dataset
from forest_model.stage1.embed import EMBEDDERS
from forest_model.stage1.options import add_induct_arguments

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='input bags (MCAP files or rosbag2 directories)')
    parser.add_argument('--out', required=True, metavar='CACHE',
                        help='output cache directory (index.json, links.npz, shard-*.npz)')
    parser.add_argument('--workers', type=int, default=1, metavar='W',
                        help='worker processes, one bag per task (default 1)')
    parser.add_argument('--resolution', type=int, default=64, metavar='R',
                        help='model grid side R: masks and RGB are R x R (default 64)')
    parser.add_argument('--embedder', choices=EMBEDDERS, default='opencv',
                        help='visual embedding for matching: opencv descriptor (default) or '
                             'dinov2 (local weights, $FOREST_DINOV2_WEIGHTS)')
    add_induct_arguments(parser)
    parser.add_argument('--shard-size', type=int, default=256, metavar='N',
                        help='samples per shard file (default 256)')
    parser.add_argument('--force', action='store_true',
                        help='rebuild even when the cache matches the inputs and config')


def run(args: argparse.Namespace) -> int:
    config = Stage1Config(resolution=args.resolution, embedder=args.embedder,
                          induct_px_per_m=args.induct_px_per_m,
                          induct_threshold=args.induct_threshold, item_views=args.item_views)
    summary = build_dataset(args.bags, args.out, config, workers=args.workers,
                            shard_size=args.shard_size, force=args.force)
    if summary.reused:
        print(f'{summary.out}: inputs and config unchanged, reusing the cache')
    print(f'events: {summary.events}  kept: {summary.kept}  '
          f'rejected: {summary.events - summary.kept}  ({summary.seconds:.1f} s)')
    for reason, count in summary.rejected.items():
        if count:
            print(f'  rejected {reason}: {count}')
    if summary.skipped:
        print(f'skipped: {summary.skipped} undecodable or invalid bag messages (listed in '
              f'{summary.out}/index.json under "skipped")')
    return 0
