# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Two `forest eval` runs of the same stows side by side (e.g. --precision fp32 and bf16, or
two checkpoints): per method and mode the N-IoU of each, and B - A with its paired 95 %
bootstrap interval over bins; --json writes the same figures.

  .venv/bin/python bench/paired_runs.py --a A/metrics.json --b B/metrics.json
      [--methods forest forest_paper] [--json OUT.json]

Several sets at once (e.g. two models on each world's test and unseen seeds), one table and
one PNG of the differences:

  .venv/bin/python bench/paired_runs.py --sets NAME=A/metrics.json:B/metrics.json ...
      --methods forest [--json OUT.json] [--png OUT.png] [--title TEXT] [--pooled]

--pooled adds the rows of all sets' stows together, per mode and over both modes (bins
resampled across the sets): the figure `forest adapt`'s switch rule reads.
"""

from __future__ import annotations

import argparse
import json

from matplotlib.figure import Figure
import numpy as np

from forest_model.evaluation.metrics import paired_bootstrap

MODES = ('direct_insert', 'sweep_insert')


def compare(a: dict, b: dict, methods) -> dict:
    """{method: {mode: {'count', 'a', 'b', 'difference': paired_bootstrap(b, a)}}}."""
    ea = {e['stow_id']: e for e in a['per_event']}
    eb = {e['stow_id']: e for e in b['per_event']}
    common = [k for k in ea if k in eb]
    out: dict = {}
    for method in methods:
        out[method] = {}
        for mode in MODES:
            ids = [k for k in common if ea[k]['mode'] == mode and method in ea[k]['n_iou']
                   and method in eb[k]['n_iou']]
            if not ids:
                continue
            va = [ea[k]['n_iou'][method] for k in ids]
            vb = [eb[k]['n_iou'][method] for k in ids]
            out[method][mode] = {'count': len(ids), 'a': float(np.mean(va)),
                                 'b': float(np.mean(vb)),
                                 'difference': paired_bootstrap(vb, va,
                                                                [ea[k]['bin_id'] for k in ids])}
    return out


def pooled(runs: list[tuple[dict, dict]], method: str) -> dict:
    """B - A of method over the stows of every (A, B) pair together: {mode or 'both':
    {'count', 'a', 'b', 'difference'}}, bins resampled across the pairs."""
    rows: dict[str, tuple[list, list, list]] = {}
    for a, b in runs:
        eb = {e['stow_id']: e for e in b['per_event']}
        for e in a['per_event']:
            other = eb.get(e['stow_id'])
            if other is None or method not in e['n_iou'] or method not in other['n_iou']:
                continue
            for key in (e['mode'], 'both'):
                va, vb, bins = rows.setdefault(key, ([], [], []))
                va.append(e['n_iou'][method])
                vb.append(other['n_iou'][method])
                bins.append(e['bin_id'])
    return {key: {'count': len(va), 'a': float(np.mean(va)), 'b': float(np.mean(vb)),
                  'difference': paired_bootstrap(vb, va, bins)}
            for key, (va, vb, bins) in sorted(rows.items())}


def _sets(args) -> int:
    """--sets: one row per set, method and mode; the differences drawn with their intervals."""
    results, runs = {}, []
    for spec in args.sets:
        name, _, pair = spec.partition('=')
        path_a, _, path_b = pair.partition(':')
        if not (name and path_a and path_b):
            raise SystemExit(f'--sets: expected NAME=A.json:B.json, got {spec!r}')
        a, b = (json.load(open(p)) for p in (path_a, path_b))
        results[name] = {'a': path_a, 'b': path_b, 'compare': compare(a, b, args.methods)}
        runs.append((a, b))
    print('| set | method | mode | stows | N-IoU A | N-IoU B | B - A [95 %, paired over bins] |')
    print('|---|---|---|---|---|---|---|')
    for name, res in results.items():
        for method, modes in res['compare'].items():
            for mode, r in modes.items():
                d = r['difference']
                print(f"| {name} | {method} | {mode.replace('_', ' ')} | {r['count']} | "
                      f"{r['a']:.3f} | {r['b']:.3f} | {d['mean']:+.3f} [{d['lo']:+.3f}, "
                      f"{d['hi']:+.3f}] |")
    if args.pooled:
        together = {method: pooled(runs, method) for method in args.methods}
        for method, modes in together.items():
            for mode, r in modes.items():
                d = r['difference']
                print(f"| all sets pooled | {method} | {mode.replace('_', ' ')} | {r['count']} "
                      f"| {r['a']:.3f} | {r['b']:.3f} | {d['mean']:+.3f} [{d['lo']:+.3f}, "
                      f"{d['hi']:+.3f}] |")
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({**results, **({'pooled': together} if args.pooled else {})}, f, indent=1)
    if args.png:
        fig = Figure(figsize=(1.6 + 1.3 * len(results), 3.4))
        ax = fig.add_subplot(1, 1, 1)
        for k, mode in enumerate(MODES):
            xs, means, los, his = [], [], [], []
            for i, res in enumerate(results.values()):
                r = res['compare'][args.methods[0]].get(mode)
                if r is not None:
                    d = r['difference']
                    xs.append(i + (k - 0.5) * 0.25)
                    means.append(d['mean'])
                    los.append(d['mean'] - d['lo'])
                    his.append(d['hi'] - d['mean'])
            ax.errorbar(xs, means, yerr=[los, his], fmt='o', capsize=4,
                        label=mode.replace('_', ' '))
        ax.axhline(0.0, color='grey', lw=0.8)
        ax.set_xticks(range(len(results)), list(results), fontsize=8)
        ax.set_ylabel(f'N-IoU, B - A ({args.methods[0]})')
        ax.set_title(args.title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--a', help='metrics.json of run A (e.g. fp32)')
    ap.add_argument('--b', help='metrics.json of run B (e.g. bf16)')
    ap.add_argument('--sets', nargs='+', metavar='NAME=A:B',
                    help='several pairs of runs, one per set (instead of --a / --b)')
    ap.add_argument('--methods', nargs='+', default=['forest', 'forest_paper'])
    ap.add_argument('--json', help='also write the figures here')
    ap.add_argument('--png', help='--sets: draw the differences (first method) here')
    ap.add_argument('--title', default='B - A', help="--sets: the plot's title")
    ap.add_argument('--pooled', action='store_true',
                    help="--sets: also every set's stows together (per mode and both)")
    args = ap.parse_args(argv)
    if args.sets:
        return _sets(args)
    if not (args.a and args.b):
        ap.error('--a and --b, or --sets')
    a, b = (json.load(open(p)) for p in (args.a, args.b))
    res = compare(a, b, args.methods)
    protocols = {m: p.get('precision', '?')
                 for run in (a, b) for m, p in run['inputs'].get('protocols', {}).items()}
    print(f'A: {args.a}\nB: {args.b}\n')
    print('| method | mode | stows | N-IoU A | N-IoU B | B - A [95 %, paired over bins] |')
    print('|---|---|---|---|---|---|')
    for method, modes in res.items():
        for mode, r in modes.items():
            d = r['difference']
            print(f"| {method} | {mode} | {r['count']} | {r['a']:.3f} | {r['b']:.3f} | "
                  f"{d['mean']:+.4f} [{d['lo']:+.4f}, {d['hi']:+.4f}] |")
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({'a': args.a, 'b': args.b, 'protocols_last_run': protocols,
                       'compare': res}, f, indent=1)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
