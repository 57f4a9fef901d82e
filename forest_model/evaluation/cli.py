# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest eval`'s command line: its options and what it prints (evaluation/run.py runs it)."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.evaluation.run import PRODUCT_SETTINGS, EvalConfig, evaluate
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import values_from
from forest_model.stage1.options import add_induct_arguments
from forest_model.world.precision import PrecisionSettings
from forest_model.world.sampling import SamplingConfig

__all__ = ['add_arguments', 'config_of', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        'Score the copy-paste and copy-paste+gravity baselines, and a FOREST checkpoint when '
        'given, on stow bags as paper section 4 does. Writes DIR/report.md (post-stow IoU by '
        'mode, size and difficulty; DLO MAE; multi-stow), DIR/metrics.json and PNG plots.')
    parser.add_argument('--bags', nargs='+', required=True, metavar='BAG',
                        help='test bags (MCAP files or rosbag2 directories)')
    parser.add_argument('--out', required=True, metavar='DIR', help='output directory')
    parser.add_argument('--checkpoint', metavar='CKPT',
                        help='FOREST world-model checkpoint (omit: baselines only)')
    parser.add_argument('--cache', metavar='DIR',
                        help='stage-1 sample cache to build or reuse (default DIR/cache)')
    parser.add_argument('--protocol', choices=('both', 'product', 'paper'), default='both',
                        help="with --checkpoint: score FOREST at the product's protocol (the "
                             "checkpoint's sampling config, which foresight_node uses; method "
                             "'forest'), at the paper's (1 sample of 50 DDIM steps from pure "
                             "noise, plain decoding, no keep-in-place; method 'forest_paper'), "
                             'or both side by side (default)')
    add_arguments_of(parser, SamplingConfig, ['seed'])
    prod = parser.add_argument_group(
        "the product protocol's settings (default: the checkpoint's sampling config)")
    add_arguments_of(prod, SamplingConfig, PRODUCT_SETTINGS, from_checkpoint=True)
    add_induct_arguments(parser)
    unseen = parser.add_argument_group(
        'a second test set from another world (reported beside --bags; nothing is chosen on it)')
    unseen.add_argument('--unseen-bags', nargs='+', metavar='BAG',
                        help='bags of a world the checkpoint never saw (e.g. `forest sim '
                             '--world unseen`, or a real cell): scored with the same '
                             'checkpoint and settings into DIR/unseen/, and its table is '
                             'printed beside the first in DIR/report.md')
    unseen.add_argument('--unseen-induct-px-per-m', type=float, metavar='PX',
                        help="that world's induct camera scale (the unseen simulator family: "
                             '320; default: --induct-px-per-m)')
    add_arguments_of(parser, PrecisionSettings)
    parser.add_argument('--threads', type=int, default=0, metavar='N',
                        help="torch CPU threads (default 0: torch's own choice, one per core)")
    parser.add_argument('--device', default='cpu', choices=('cpu', 'cuda'),
                        help='where the world model predicts (default cpu; the DLO predictor '
                             'and the baselines run on the CPU either way)')
    parser.add_argument('--max-events', type=int, metavar='N',
                        help='score only the first N stage-1 samples')
    parser.add_argument('--dlo', metavar='DLO.pt',
                        help='DLO predictor (default: the shipped one, when present)')
    parser.add_argument('--no-dlo', action='store_true', help='skip the DLO rows')
    parser.add_argument('--no-multistow', action='store_true',
                        help='skip the multi-stow rollouts (the slowest part)')
    ranking = parser.add_argument_group(
        'ranking (bags of forest sim --branches: the alternatives of each pre-stow state)')
    ranking.add_argument('--value-head', metavar='PT',
                         help="a value head (forest train-value) ranked beside FOREST's score "
                              "as method 'forest_value'")
    ranking.add_argument('--save-ranking', metavar='NPZ',
                         help="write each branched state's candidate features, realized and "
                              'repeated values: training data of forest train-value')
    parser.add_argument('--qualitative', type=int, default=6, metavar='N',
                        help='rows per qualitative grid (default 6)')
    parser.add_argument('--json', action='store_true', help='print metrics.json to stdout')


def config_of(args: argparse.Namespace) -> EvalConfig:
    """The evaluation the command line asks for."""
    try:
        sampling = values_from(args, SamplingConfig)
    except ConfigError as exc:
        raise InvalidInputError(f'sampling: {exc}') from exc
    return EvalConfig(
        bags=tuple(args.bags), out=Path(args.out), checkpoint=args.checkpoint,
        cache=args.cache, protocol=args.protocol, seed=args.seed, sampling=sampling,
        induct_px_per_m=args.induct_px_per_m, induct_threshold=args.induct_threshold,
        item_views=args.item_views, unseen_bags=tuple(args.unseen_bags or ()),
        unseen_induct_px_per_m=args.unseen_induct_px_per_m, precision=args.precision,
        threads=args.threads, device=args.device, max_events=args.max_events, dlo=args.dlo,
        use_dlo=not args.no_dlo, multistow=not args.no_multistow,
        qualitative=args.qualitative, value_head=args.value_head,
        save_ranking=args.save_ranking)


def run(args: argparse.Namespace) -> int:
    metrics = evaluate(config_of(args))
    out = Path(args.out)
    if args.json:
        sys.stdout.write((out / 'metrics.json').read_text() + '\n')
        return 0
    sets = [('', metrics['post_iou'])]
    if metrics.get('unseen'):
        sets.append(('unseen world: ', metrics['unseen']['post_iou']))
    for prefix, table in sets:
        for mode, entry in table.items():
            cells = ', '.join(f'{m} {v["n_iou"]:.3f}' for m, v in entry['methods'].items())
            print(f'{prefix}{mode} ({entry["count"]} events) N-IoU: {cells}')
    print(f'wrote {out / "report.md"}, {out / "metrics.json"} and '
          f'{len(metrics["plots"])} plots ({metrics["inputs"]["seconds"]:.1f} s)')
    return 0
