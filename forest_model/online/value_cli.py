# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest train-value`: fit the pod value head on judged pod decisions."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from forest_model.errors import InvalidInputError
from forest_model.online.pod_value import FEATURES, ValueTraining, train_value_head
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import values_from

__all__ = ['add_arguments', 'load_ranking', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        'Fit the pod value head (forest_model/online/pod_value.py) on decisions whose every '
        'candidate was executed (forest plan-eval --pod --judge on --save-ranking NPZ), and '
        'print its per-state Spearman and top-1 agreement on held-out states.')
    parser.add_argument('data', nargs='+', metavar='NPZ', help='ranking data files')
    parser.add_argument('--out', required=True, metavar='PT', help='value head to write')
    parser.add_argument('--holdout', type=float, default=0.2, metavar='F',
                        help='share of states held out for the printed check (default 0.2)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    add_arguments_of(parser, ValueTraining)


def load_ranking(paths: list[str]) -> dict[str, np.ndarray]:
    """The files' rows, with group ids made distinct across files."""
    parts, offset = [], 0
    for path in paths:
        if not Path(path).is_file():
            raise InvalidInputError(f'data: no such file: {path}')
        with np.load(path) as d:
            part = {k: d[k] for k in ('x', 'y', 'group', 'mode')}
        part['group'] = part['group'] + offset
        offset = int(part['group'].max()) + 1
        parts.append(part)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def ranking_scores(values: np.ndarray, y: np.ndarray, group: np.ndarray) -> dict[str, float]:
    """Per-state Spearman, top-1 agreement and regret (m) of values against y."""
    rho, top1, regret = [], [], []
    for g in np.unique(group):
        rows = group == g
        v, t = values[rows], y[rows]
        if len(t) < 2:
            continue
        if np.ptp(v) > 0 and np.ptp(t) > 0:
            rho.append(spearmanr(v, t)[0])
        top1.append(float(np.argmax(v) == np.argmax(t)))
        regret.append(float(t.max() - t[np.argmax(v)]))
    # NaN where no held-out state has two distinct values (e.g. a tiny or tied set)
    return {'spearman': float(np.nanmean(rho)) if rho else float('nan'),
            'top1': float(np.mean(top1)) if top1 else float('nan'),
            'regret_m': float(np.mean(regret)) if regret else float('nan'),
            'states': len(top1)}


def run(args: argparse.Namespace) -> int:
    if not 0.0 <= args.holdout < 1.0:
        raise InvalidInputError(f'--holdout: expected in [0, 1), got {args.holdout}')
    cfg = ValueTraining(**values_from(args, ValueTraining))
    data = load_ranking(args.data)
    states = np.unique(data['group'])
    rng = np.random.default_rng(cfg.seed)
    held = set(rng.choice(states, size=int(len(states) * args.holdout), replace=False).tolist())
    test = np.isin(data['group'], list(held))
    train = ~test
    head = train_value_head(data['x'][train], data['y'][train], data['group'][train], cfg,
                            progress=not args.no_progress)
    meta = {'data': list(args.data), 'rows': int(train.sum()), 'training': cfg.__dict__}
    if test.any():
        scores = ranking_scores(head.value(data['x'][test]), data['y'][test],
                                data['group'][test])
        capacity = ranking_scores(data['x'][test][:, FEATURES.index('capacity_dlo_m')],
                                  data['y'][test], data['group'][test])
        meta['holdout'] = {'value_head': scores, 'capacity_dlo': capacity}
        for name, s in meta['holdout'].items():
            print(f'{name}: Spearman {s["spearman"]:.3f}, top-1 {s["top1"]:.3f}, regret '
                  f'{s["regret_m"]:.4f} m on {s["states"]} held-out states')
    head.save(args.out, meta)
    print(f'wrote {args.out}')
    return 0
