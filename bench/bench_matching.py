# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Stage 1 matching accuracy against the simulator's ground truth, per mode and per prior.

Generates events in memory with forest_model.sim (training seeds for tuning, test seeds for
the report), embeds every instance once per embedder, then runs the production
``match_items`` under each configuration. "Right" = every pre item and the new item matched
to its true post instance. Ground truth is used here only, never by the pipeline.

    .venv/bin/python bench/bench_matching.py [--events 150] [--tune]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import itertools

import numpy as np

from forest_model.errors import CheckpointError
from forest_model.sim.generate import generate_events
from forest_model.stage1.build import Stage1Config, match_post_to_pre
from forest_model.stage1.embed import DinoV2Embedder, OpenCVDescriptor
from forest_model.stage1.filtering import Rejection
from forest_model.stage1.masks import label_ids, mask_boxes, masks_from_labels
from forest_model.stage1.matching import MatchConfig, box_centres, match_items

TRAIN_SEEDS = (101, 102, 103)
TEST_SEEDS = (201, 202, 203)


class ZeroEmbedder:
    """No appearance at all: cosine is constant, only the priors decide."""

    def embed(self, rgb, masks):
        out = np.zeros((masks.shape[0], 1), np.float32)
        out[:, 0] = 1.0
        return out


def featurize(events, embedder):
    """Per count-valid event: embeddings, centres, intent, ids, ground truth."""
    rows = []
    for ev in events:
        pre_m, post_m = masks_from_labels(ev.pre_labels), masks_from_labels(ev.post_labels)
        if post_m.shape[0] != pre_m.shape[0] + 1 or pre_m.shape[0] == 0:
            continue
        rows.append(dict(
            mode=int(ev.intent.mode), intent=ev.intent,
            pre_e=embedder.embed(ev.pre_rgb, pre_m), post_e=embedder.embed(ev.post_rgb, post_m),
            pre_c=box_centres(mask_boxes(pre_m)), post_c=box_centres(mask_boxes(post_m)),
            pre_ids=label_ids(ev.pre_labels), post_ids=label_ids(ev.post_labels),
            gt=ev.ground_truth, n_pre=pre_m.shape[0]))
    return rows


def correct(row, result) -> bool:
    gt = row['gt']
    true_post = np.asarray(gt.post_label_of_pre)[row['pre_ids'] - 1]
    return bool(np.array_equal(row['post_ids'][result.post_of_pre], true_post)
                and row['post_ids'][result.new_post] == gt.new_item_post_label)


def accuracy(rows, config: MatchConfig) -> dict[int, float]:
    out = {}
    for mode in (0, 1):
        sel = [r for r in rows if r['mode'] == mode]
        ok = [correct(r, match_items(r['pre_e'], r['post_e'], r['pre_c'], r['post_c'],
                                     r['intent'], config)) for r in sel]
        out[mode] = 100.0 * float(np.mean(ok)) if ok else float('nan')
    return out


def events_of(seeds, n):
    return [ev for s in seeds for ev in generate_events(n, s, progress=False)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--events', type=int, default=150, help='events per seed')
    parser.add_argument('--tune', action='store_true', help='grid-search defaults on train')
    args = parser.parse_args(argv)
    default = MatchConfig()
    if args.tune:
        train = featurize(events_of(TRAIN_SEEDS, args.events), OpenCVDescriptor())
        print(f'tuning on {len(train)} count-valid training events (seeds {TRAIN_SEEDS})')
        weak = featurize(events_of(TRAIN_SEEDS, args.events), ZeroEmbedder())
        grid = itertools.product((0.0, 0.05, 0.1, 0.2, 0.5, 1.0), (0.0, 0.05, 0.1, 0.2, 0.5),
                                 (0.03, 0.05, 0.1, 0.2))
        scored = []
        for lp, lo, sg in grid:
            acc = accuracy(train, MatchConfig(lp, lo, sg))
            # Tie-break: the priors' own accuracy (robustness when appearance is ambiguous).
            prior_acc = accuracy(weak, MatchConfig(lp, lo, sg))
            scored.append((round(acc[0] + acc[1], 6), prior_acc[0] + prior_acc[1], lp, lo, sg,
                           acc, prior_acc))
        for s in sorted(scored, reverse=True)[:10]:
            print(f'  lambda_pos={s[2]} lambda_ord={s[3]} sigma={s[4]}: '
                  f'DI {s[5][0]:.1f}%  SI {s[5][1]:.1f}%  (priors only: '
                  f'DI {s[6][0]:.1f}%  SI {s[6][1]:.1f}%)')
    test_events = events_of(TEST_SEEDS, args.events)
    embedders = {'opencv': OpenCVDescriptor(), 'none (priors only)': ZeroEmbedder()}
    try:
        embedders['dinov2'] = DinoV2Embedder()
    except CheckpointError as exc:
        print(f'dinov2: not measured ({exc})')
    variants = {'defaults': default, 'no position prior': replace(default, lambda_pos=0.0),
                'no order prior': replace(default, lambda_ord=0.0),
                'no priors': replace(default, lambda_pos=0.0, lambda_ord=0.0)}
    print(f'\ntest seeds {TEST_SEEDS}, {args.events} events each; defaults {default}')
    print('| embedding | priors | direct insert | sweep insert |')
    print('|---|---|---|---|')
    for name, embedder in embedders.items():
        rows = featurize(test_events, embedder)
        n = {m: sum(r['mode'] == m for r in rows) for m in (0, 1)}
        for vname, cfg in variants.items():
            acc = accuracy(rows, cfg)
            print(f'| {name} | {vname} | {acc[0]:.1f}% (n={n[0]}) | {acc[1]:.1f}% (n={n[1]}) |')
    # Full pipeline with the consistency filter: what is kept and how right it is.
    config = Stage1Config(resolution=64)
    kept, right, rejected = {0: 0, 1: 0}, {0: 0, 1: 0}, {}
    for ev in test_events:
        out = match_post_to_pre(ev.pre_rgb, ev.pre_labels, ev.post_rgb, ev.post_labels,
                                ev.intent, config)
        if isinstance(out, Rejection):
            rejected[out.reason.value] = rejected.get(out.reason.value, 0) + 1
            continue
        m = int(ev.intent.mode)
        kept[m] += 1
        row = dict(pre_ids=out.pre_ids, post_ids=out.post_ids, gt=ev.ground_truth)
        right[m] += correct(row, out.match)
    print(f'\npipeline (match_post_to_pre, defaults) on {len(test_events)} test events: '
          f'rejected {rejected}')
    for m, name in ((0, 'direct'), (1, 'sweep')):
        print(f'  {name}: kept {kept[m]}, matched right {100.0 * right[m] / max(kept[m], 1):.1f}%')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
