# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Two `forest eval` runs of the same stows side by side (e.g. --precision fp32 and bf16):
per method and mode the N-IoU of each, and B - A with its paired 95 % bootstrap interval over
bins; --json writes the same figures.

  .venv/bin/python bench/paired_runs.py --a A/metrics.json --b B/metrics.json
      [--methods forest forest_paper] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--a', required=True, help='metrics.json of run A (e.g. fp32)')
    ap.add_argument('--b', required=True, help='metrics.json of run B (e.g. bf16)')
    ap.add_argument('--methods', nargs='+', default=['forest', 'forest_paper'])
    ap.add_argument('--json', help='also write the figures here')
    args = ap.parse_args(argv)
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
