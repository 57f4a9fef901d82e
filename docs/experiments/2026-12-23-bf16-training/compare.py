#!/usr/bin/env python
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training curves of two `forest train --stage world` runs side by side (e.g. --precision
fp32 and bf16, same seed, data and steps): loss and held-out N-IoU, a PNG and a JSON.

  python compare.py --runs fp32=RUN_A/world.pt bf16=RUN_B/world.pt --out DIR
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import numpy as np
import torch

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402


def history(path: str) -> dict:
    data = torch.load(path, map_location='cpu', weights_only=True)
    return {'loss': [list(map(float, x)) for x in data['history']['loss']],
            'eval': [list(map(float, x)) for x in data['history']['eval']]}


def smooth(values: np.ndarray, width: int = 5) -> np.ndarray:
    kernel = np.ones(width) / width
    return np.convolve(values, kernel, mode='valid')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', nargs='+', required=True, help='NAME=world.pt ...')
    parser.add_argument('--out', required=True)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = {name: history(path) for name, path in (r.split('=', 1) for r in args.runs)}
    fig, (ax_loss, ax_eval) = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, h in runs.items():
        steps, loss = np.array(h['loss']).T
        ax_loss.plot(steps[4:], smooth(loss), label=name)
        ev = np.array(h['eval'])
        ax_eval.plot(ev[:, 0], ev[:, 1], marker='o', label=name)
    ax_loss.set(xlabel='step', ylabel='training loss (mean of 5 logged steps)', yscale='log')
    ax_eval.set(xlabel='step', ylabel='held-out N-IoU')
    for ax in (ax_loss, ax_eval):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'curves.png', dpi=120)
    summary = {}
    for name, h in runs.items():
        steps, loss = np.array(h['loss']).T
        summary[name] = {'eval': h['eval'],
                         'loss_first_50': float(loss[steps <= 50].mean()),
                         'loss_last_100': float(loss[steps > steps.max() - 100].mean())}
    (out / 'curves.json').write_text(json.dumps(summary, indent=1))
    for name, s in summary.items():
        evals = ', '.join(f'{int(st)}: {n:.3f}' for st, n, _ in s['eval'])
        print(f'{name}: loss first 50 steps {s["loss_first_50"]:.4f}, last 100 '
              f'{s["loss_last_100"]:.4f}; held-out N-IoU {evals}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
