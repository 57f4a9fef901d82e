# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Simulator benchmark: events per second per core, phenomena, CP+gravity N-IoU per mode.

Usage: python bench/bench_sim.py [--events 200] [--height 256] [--difficulty-events 1000]
       [--engine pymunk|bullet] [--world base|randomized|unseen]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import sys
import time

import cv2
import numpy as np

from forest_model.geometry import copy_paste_gravity, iou
from forest_model.sim import SimConfig, generate_events, phenomenon_rates
from forest_model.stage1.canonical import canonicalize_item
from forest_model.types import StowEvent


def cpg_n_iou(event: StowEvent, resolution: int = 64) -> float | None:
    """Baseline N-IoU of one successful event on an R x R grid (None when not scorable)."""
    gt = event.ground_truth
    if not event.success or gt is None or gt.new_item_post_label == 0:
        return None

    def grid(lab):
        return cv2.resize(lab, (resolution, resolution), interpolation=cv2.INTER_NEAREST)
    pre, post = grid(event.pre_labels), grid(event.post_labels)
    n = int(event.pre_labels.max())
    slots = np.zeros((n + 1, resolution, resolution), bool)  # (S, R, R)
    for i in range(1, n + 1):
        slots[i] = pre == i
    new = post == gt.new_item_post_label  # (R, R)
    if not new.any():
        return None
    pred = copy_paste_gravity(slots, canonicalize_item(new), event.intent.as_vector())
    return iou(pred[0], new)



def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--events', type=int, default=200)
    p.add_argument('--height', type=int, default=256)
    p.add_argument('--difficulty-events', type=int, default=1000)
    p.add_argument('--seed', type=int, default=2000, help='default: the test seed')
    p.add_argument('--engine', default='pymunk', help='pymunk (default) or bullet')
    p.add_argument('--world', default='base', help="the engine's world family (default base)")
    args = p.parse_args(argv)
    sim = SimConfig(height_px=args.height, engine=args.engine, family=args.world)
    rates = []
    for rep in range(3):
        t = time.perf_counter()
        n = sum(1 for _ in generate_events(args.events, 50 + rep, config=sim,
                                           progress=False))
        rates.append(n / (time.perf_counter() - t))
    print(f'sim ({args.engine} {args.world}): {np.median(rates):.1f} events/s on one core '
          f'(median of 3, {args.events} events, {args.height} px; goal >= 20)')
    if args.difficulty_events:
        evs = list(generate_events(args.difficulty_events, args.seed,
                                   config=replace(sim, height_px=64), progress=True))
        print('phenomena:', ', '.join(f'{k} {v:.1%}' for k, v in phenomenon_rates(evs).items()))
        scores: dict[int, list[float]] = {0: [], 1: []}
        for e in evs:
            v = cpg_n_iou(e)
            if v is not None:
                scores[int(e.intent.mode)].append(v)
        for mode, name in ((0, 'direct insert'), (1, 'sweep insert')):
            print(f'copy-paste+gravity N-IoU, {name}: {np.mean(scores[mode]):.3f} '
                  f'({len(scores[mode])} successful events, R=64, seed {args.seed})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
