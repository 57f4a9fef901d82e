#!/usr/bin/env python3
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The adaptation learning curve: N-IoU on a held-out test set against the number of stows a
checkpoint was adapted on (`forest train --recipe adapt --init CKPT --max-stows N`), beside
copy-paste + gravity, from the metrics.json files of `forest eval`.

    tools/adaptation_curve.py --out curve.png 0=eval_zero_shot 100=eval_n100 ... \
        [--seconds 100=412 ...]

Writes the PNG and prints a markdown table (N, N-IoU and O-IoU per mode, CP+G, seconds).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from matplotlib.figure import Figure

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
        table = json.loads((path / 'metrics.json').read_text())['post_iou']
        rows.append((n, {m: table[m]['methods'] for m in MODES if m in table}))
    fig = Figure(figsize=(8, 3.4))
    for k, mode in enumerate(MODES):
        ax = fig.add_subplot(1, 2, k + 1)
        xs = [max(n, 30) for n, _ in rows]  # 0 drawn at the left edge of the log axis
        ax.plot(xs, [r[mode]['forest']['n_iou'] for _, r in rows], 'o-', label='FOREST')
        ax.plot(xs, [r[mode]['cp_gravity']['n_iou'] for _, r in rows], 's--', label='CP+G')
        ax.set_xscale('log')
        ax.set_xticks(xs, [str(n) for n, _ in rows])
        ax.set_title(mode.replace('_', ' '))
        ax.set_xlabel('adaptation stows')
        ax.set_ylabel('N-IoU')
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print('| stows | N-IoU direct: FOREST / CP+G | N-IoU sweep: FOREST / CP+G | '
          'O-IoU direct | O-IoU sweep | training s |')
    print('|---|---|---|---|---|---|')
    for n, r in rows:
        d, s = r['direct_insert'], r['sweep_insert']
        print(f'| {n} | {d["forest"]["n_iou"]:.3f} / {d["cp_gravity"]["n_iou"]:.3f} | '
              f'{s["forest"]["n_iou"]:.3f} / {s["cp_gravity"]["n_iou"]:.3f} | '
              f'{d["forest"]["o_iou"]:.3f} | {s["forest"]["o_iou"]:.3f} | '
              f'{seconds.get(n, 0):.0f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
