# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest eval`: stage 1 on bags, baselines (+ a checkpoint), DLO, multi-stow, report, plots."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

import torch

from forest_model.checkpoints import default_dlo_path
from forest_model.dlo import DloPredictor
from forest_model.errors import ConfigError, InvalidInputError
from forest_model.evaluation.multistow import MODES, build_chains, run_multistow
from forest_model.evaluation.predictors import (
    Predictor,
    baseline_predictors,
    forest_predictor,
    placement_predictor,
)
from forest_model.evaluation.report import write_plots, write_report
from forest_model.evaluation.runner import (
    dlo_table,
    headline,
    per_event_records,
    reliability,
    score_events,
)
from forest_model.evaluation.samples import finite_json, stage1_samples
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import override, values_from
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.options import add_induct_arguments
from forest_model.world.model import WorldModel
from forest_model.world.precision import PrecisionSettings
from forest_model.world.sampling import PAPER_SAMPLING, SamplingConfig

__all__ = ['NODE_BASELINE', 'PRODUCT_SETTINGS', 'PROTOCOL_BASELINES', 'PROTOCOL_ITEMS',
           'add_arguments', 'evaluate', 'run']

#: Copy-paste + gravity on the item read from the induct image (the node's item): the
#: baseline of the product protocol and what foresight_node's fallback publishes.
NODE_BASELINE = 'cp_gravity_node'
#: The new item each protocol scores (stage1.sample.ITEM_SOURCES) and its baseline method.
PROTOCOL_ITEMS = {'product': 'induct', 'paper': 'post'}
PROTOCOL_BASELINES = {'product': NODE_BASELINE, 'paper': 'cp_gravity'}
#: the sampling settings of the product protocol the command line sets (--seed: both).
PRODUCT_SETTINGS = ('steps', 'samples', 'direct_strength', 'sweep_strength', 'prior_decode',
                    'snap_iou', 'new_snap_iou')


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
    parser.add_argument('--qualitative', type=int, default=6, metavar='N',
                        help='rows per qualitative grid (default 6)')
    parser.add_argument('--json', action='store_true', help='print metrics.json to stdout')


def _dlo_path(args: argparse.Namespace) -> Path | None:
    if args.no_dlo:
        return None
    if args.dlo:
        return Path(args.dlo)
    path = default_dlo_path()
    return path if path.is_file() else None


def sampling_of(args: argparse.Namespace, model: WorldModel) -> SamplingConfig:
    """The checkpoint's sampling config with the command line's settings."""
    try:
        return override(model.sampling, values_from(args, SamplingConfig))
    except ConfigError as exc:
        raise InvalidInputError(f'sampling: {exc}') from exc


def evaluate(args: argparse.Namespace) -> dict:
    """Run the whole evaluation; returns the metrics dict (also written to DIR)."""
    t0 = time.perf_counter()
    if args.threads < 0:
        raise InvalidInputError(f'--threads: expected >= 0, got {args.threads}')
    if args.threads:
        torch.set_num_threads(args.threads)
    device = getattr(args, 'device', 'cpu')
    if device == 'cuda' and not torch.cuda.is_available():
        raise InvalidInputError('--device: cuda requested but no CUDA device is available')
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # The paper's protocol scores the paper's proxy for the item (the post-stow mask); the
    # product's scores the item read from the induct image as foresight_node reads it, beside
    # copy-paste + gravity on that same item (what the node's fallback answers with).
    predictors = baseline_predictors('post')
    predictors[NODE_BASELINE] = baseline_predictors('induct')['cp_gravity']
    model = None
    protocols: dict[str, dict] = {}
    confidences: dict[str, dict[str, float]] = {}
    # The multi-stow rollouts predict the same stow_ids again from predicted pre states: they
    # get predictors of their own that record no confidence, so each event's confidence stays
    # that of its single-stow prediction (the one its N-IoU scores).
    rollout_predictors: dict[str, Predictor] = {}
    if args.checkpoint:
        model = WorldModel.load(args.checkpoint, device=device,
                                precision=args.precision)
        if model.placement is not None:       # what its diffusion starts from, on its own
            predictors['placement'] = placement_predictor(model.placement, item='induct')
        chosen = {'paper': ('forest_paper', PAPER_SAMPLING.with_(seed=args.seed)),
                  'product': ('forest', sampling_of(args, model))}
        for name in (('paper', 'product') if args.protocol == 'both' else (args.protocol,)):
            method, sampling = chosen[name]
            item = PROTOCOL_ITEMS[name]
            confidences[method] = {}
            predictors[method] = forest_predictor(model, sampling, item=item,
                                                  as_node=name == 'product',
                                                  confidences=confidences[method])
            rollout_predictors[method] = forest_predictor(model, sampling, item=item,
                                                          as_node=name == 'product')
            protocols[method] = {'protocol': name, 'sampling': sampling.to_dict(),
                                 'describe': sampling.describe(), 'item': item,
                                 'precision': model.precision.describe(),
                                 'baseline': PROTOCOL_BASELINES[name]}
    resolution = model.resolution if model is not None else 64
    cache_dir = Path(args.cache) if args.cache else out / 'cache'
    chosen_samples = stage1_samples(
        args.bags, cache_dir, Stage1Config(resolution=resolution,
                                           induct_px_per_m=args.induct_px_per_m,
                                           induct_threshold=args.induct_threshold),
        max_slots=None if model is None else model.max_slots, max_events=args.max_events)
    summary, samples = chosen_samples.summary, chosen_samples.samples
    failed, skipped = chosen_samples.failed, chosen_samples.too_many_slots

    scored = score_events(samples, predictors)
    methods = list(predictors)
    metrics: dict = {
        'inputs': {
            'bags': [str(b) for b in args.bags], 'cache': str(cache_dir),
            'stage1_events': summary.events, 'stage1_kept': summary.kept,
            'events': len(scored.samples),
            'direct_insert': sum(s.mode == 0 for s in scored.samples),
            'sweep_insert': sum(s.mode == 1 for s in scored.samples),
            'skipped_failed_stows': failed, 'skipped_too_many_slots': skipped,
            'checkpoint': args.checkpoint, 'model': model.name if model else None,
            'protocols': protocols,
        },
        'methods': methods,
        'post_iou': scored.table(),
        'headline': headline(scored, protocols),
        'reliability': {m: reliability(scored, m, conf) for m, conf in confidences.items()},
    }
    swapped = [m for m in methods if m != 'copy_paste']
    dlo_path = _dlo_path(args)
    metrics['dlo'] = None
    if dlo_path is not None:
        dlo = DloPredictor.load(dlo_path)
        if dlo.resolution != resolution:
            raise InvalidInputError(f'--dlo: predictor resolution {dlo.resolution} != model '
                                    f'resolution {resolution}')
        metrics['dlo'] = dlo_table(dlo, scored, swapped)
    metrics['inputs']['dlo'] = str(dlo_path) if dlo_path else None

    metrics['multistow'] = None
    if not getattr(args, 'no_multistow', False):
        chains = build_chains(scored.samples, min_length=2)
        modes = {m: (MODES if m == 'forest' else ('teacher', 'rollout')) for m in swapped}
        metrics['multistow'] = run_multistow(chains, {m: rollout_predictors.get(m, predictors[m])
                                                      for m in swapped},
                                             modes=modes, teacher=scored.preds)
    metrics['per_event'] = per_event_records(scored)
    for row in metrics['per_event']:
        row['confidence'] = {m: c.get(row['stow_id']) for m, c in confidences.items()}
    if getattr(args, 'unseen_bags', None):
        metrics['unseen'] = _evaluate_unseen(args, out)
    metrics['inputs']['seconds'] = time.perf_counter() - t0
    plots = write_plots(out, metrics, scored.samples, scored.preds,
                        qualitative_rows=args.qualitative)
    metrics['inputs']['seconds'] = time.perf_counter() - t0
    metrics['plots'] = plots
    (out / 'metrics.json').write_text(json.dumps(finite_json(metrics), indent=1))
    write_report(out, metrics, plots)
    return metrics


def _evaluate_unseen(args: argparse.Namespace, out: Path) -> dict:
    """The same evaluation on --unseen-bags into out/unseen; its headline for the report."""
    px = args.unseen_induct_px_per_m
    sub = argparse.Namespace(**{**vars(args), 'bags': args.unseen_bags, 'out': out / 'unseen',
                                'cache': None, 'unseen_bags': None, 'json': False,
                                'induct_px_per_m': args.induct_px_per_m if px is None else px})
    got = evaluate(sub)
    return {'bags': got['inputs']['bags'], 'events': got['inputs']['events'],
            'induct_px_per_m': sub.induct_px_per_m, 'report': 'unseen/report.md',
            'stage1_events': got['inputs']['stage1_events'],
            'stage1_kept': got['inputs']['stage1_kept'], 'post_iou': got['post_iou'],
            'headline': got['headline']}


def run(args: argparse.Namespace) -> int:
    metrics = evaluate(args)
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
