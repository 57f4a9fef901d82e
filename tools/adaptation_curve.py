#!/usr/bin/env python3
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The adaptation learning curve: N-IoU on a held-out test set against the number of stows a
checkpoint was adapted on (`forest adapt --max-stows N`), beside copy-paste + gravity, from
the metrics.json files of `forest eval --protocol product` (the first point: the start).

    tools/adaptation_curve.py --out curve.png 0=eval_zero_shot 100=eval_n100 ... \
        [--seconds 100=412 ...]

Writes the PNG and prints a markdown table (N, N-IoU and O-IoU per mode, CP+G, seconds).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from matplotlib.figure import Figure

from forest_model.evaluation.metrics import paired_bootstrap

MODES = ('direct_insert', 'sweep_insert')


def _point(arg: str) -> tuple[int, Path]:
    n, _, path = arg.partition('=')
    return int(n), Path(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('points', nargs='+', metavar='N=EVAL_DIR')
    parser.add_argument('--out', type=Path, required=True)
    parser.add_argument('--seconds', nargs='*', default=[], metavar='N=S',
                        help='training wall time of each point')
    parser.add_argument('--title', default='adaptation on the unseen world')
    args = parser.parse_args(argv)
    seconds = {int(k): float(v) for k, v in (s.split('=') for s in args.seconds)}
    rows = []
    for n, path in sorted(_point(p) for p in args.points):
        rows.append((n, json.loads((path / 'metrics.json').read_text())))
    start = rows[0][1]
    fig = Figure(figsize=(8, 3.4))
    for k, mode in enumerate(MODES):
        ax = fig.add_subplot(1, 2, k + 1)
        xs = [max(n, 30) for n, _ in rows]  # 0 drawn at the left edge of the log axis
        heads = [m['headline']['product'][mode] for _, m in rows]
        ax.plot(xs, [h['n_iou'] for h in heads], 'o-', label='FOREST')
        ax.fill_between(xs, [h['baseline_n_iou'] + h['difference']['lo'] for h in heads],
                        [h['baseline_n_iou'] + h['difference']['hi'] for h in heads],
                        alpha=0.2, label='95 % (paired with CP+G)')
        ax.plot(xs, [h['baseline_n_iou'] for h in heads], 's--', label='CP+G')
        ax.set_xscale('log')
        ax.set_xticks(xs, [str(n) for n, _ in rows])
        ax.set_title(mode.replace('_', ' '))
        ax.set_xlabel('adaptation stows')
        ax.set_ylabel('N-IoU')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print("Product protocol (the node's item and sampling); each cell: N-IoU, then FOREST - "
          'CP+G and FOREST - the start (N = the first point), paired 95 % intervals over bins.'
          '\n')
    timed = ' training s |' if seconds else ''
    print('| stows | direct N-IoU | direct - CP+G | direct - start | sweep N-IoU | sweep - CP+G '
          '| sweep - start |' + timed)
    print('|---|---|---|---|---|---|---|' + ('---|' if seconds else ''))
    for n, m in rows:
        cells = []
        for mode in MODES:
            h = m['headline']['product'][mode]
            d = h['difference']
            vs = _versus_start(m, start, mode)
            cells += [f'{h["n_iou"]:.3f}', f'{d["mean"]:+.3f} [{d["lo"]:+.3f}, {d["hi"]:+.3f}]',
                      f'{vs["mean"]:+.3f} [{vs["lo"]:+.3f}, {vs["hi"]:+.3f}]']
        print(f'| {n} | ' + ' | '.join(cells) + ' |'
              + (f' {seconds.get(n, 0):.0f} |' if seconds else ''))
    return 0


def _versus_start(metrics: dict, start: dict, mode: str) -> dict:
    """FOREST's N-IoU here minus at the start, paired per stow, bootstrap over bins."""
    here = {e['stow_id']: e for e in metrics['per_event'] if e['mode'] == mode}
    then = {e['stow_id']: e for e in start['per_event'] if e['mode'] == mode}
    ids = [k for k in here if k in then]
    return paired_bootstrap([here[k]['n_iou']['forest'] for k in ids],
                            [then[k]['n_iou']['forest'] for k in ids],
                            [here[k]['bin_id'] for k in ids])


if __name__ == '__main__':
    raise SystemExit(main())
