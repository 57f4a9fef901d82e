# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Every method of a `forest eval` metrics.json against copy-paste + gravity on the same
item, with paired 95 % bootstrap intervals over bins, and the simulator's ceiling of
bench/sim_spread.py --json beside it (its own interval over bins), as a markdown table.

  .venv/bin/python bench/paired_table.py --metrics DIR/metrics.json [--spread SPREAD.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from forest_model.evaluation.metrics import paired_bootstrap

#: (method, label, its baseline: CP+G on the same new item).
ROWS = (('copy_paste', 'copy-paste (post-stow item)', 'cp_gravity'),
        ('cp_gravity', 'CP+G (post-stow item)', 'cp_gravity'),
        ('cp_gravity_node', "CP+G (node's item, from the induct image; vs the post-stow item)",
         'cp_gravity'),
        ('placement', "placement U-Net (node's item)", 'cp_gravity_node'),
        ('forest', "FOREST product 16 x 10 (node's item)", 'cp_gravity_node'),
        ('forest_paper', 'FOREST paper 1 x 50 (post-stow item)', 'cp_gravity'))
MODES = ('direct_insert', 'sweep_insert')


def _bin_of(stow_id: str) -> str:
    return stow_id.rsplit('-', 1)[0]  # stow-SEED-BIN-STEP -> stow-SEED-BIN


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--metrics', required=True)
    ap.add_argument('--spread', default=None, help='bench/sim_spread.py --json output')
    args = ap.parse_args()
    events = json.load(open(args.metrics))['per_event']
    print('N-IoU of the new item (O-IoU of the old items); difference to CP+G on the same '
          'item with its paired 95 % bootstrap interval over bins.\n')
    print('| method | ' + ' | '.join(f'{m} N-IoU (O-IoU) | {m} - CP+G [95 %]' for m in
                                      ('direct', 'sweep')) + ' |')
    print('|---|---|---|---|---|')
    for name, label, base in ROWS:
        cells = []
        for mode in MODES:
            evs = [e for e in events if e['mode'] == mode and name in e['n_iou']]
            if not evs:
                cells += ['-', '-']
                continue
            a = [e['n_iou'][name] for e in evs]
            b = [e['n_iou'][base] for e in evs]
            o = float(np.mean([e['o_iou'][name] for e in evs]))
            cells.append(f'{np.mean(a):.3f} ({o:.3f}), n={len(a)}')
            if name == base:
                cells.append('-')
            else:
                d = paired_bootstrap(a, b, [e['bin_id'] for e in evs])
                cells.append(f"{d['mean']:+.3f} [{d['lo']:+.3f}, {d['hi']:+.3f}]")
        print(f'| {label} | ' + ' | '.join(cells) + ' |')
    if args.spread:
        stows = json.load(open(args.spread))['stows']
        cells = []
        for mode_index in (0, 1):
            group = [s for s in stows if s['mode'] == mode_index
                     and np.isfinite(s['scores']['pairwise_n_iou'])]
            n = [s['scores']['pairwise_n_iou'] for s in group]
            o = np.nanmean([s['scores']['pairwise_o_iou'] for s in group])
            cp = [s['scores']['cp_gravity_n_iou'] for s in group]
            d = paired_bootstrap(n, cp, [_bin_of(s['stow_id']) for s in group])
            cells += [f'{np.mean(n):.3f} ({o:.3f}), n={len(n)}',
                      f"{d['mean']:+.3f} [{d['lo']:+.3f}, {d['hi']:+.3f}] (CP+G on the "
                      'replays)']
        print('| simulator ceiling: two outcomes of one pre-stow state (pairwise) | '
              + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()
