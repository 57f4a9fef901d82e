#!/usr/bin/env python3
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Write a pod sample bag: one /pod/stow message per pod, the pod's first item and every bin
of the pod as its camera sees it before that stow (forest_model.evaluation.pod's protocol:
the pod's cell, bins, pre-fill, item stream and render seeds; pod p has 4 + p % 5 bins).

    tools/make_pod_bag.py --out bags/sample_pod --seed 6000 --pods 6 --height 64

Deterministic: the same arguments write the same messages. Prints one line per pod stow.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
import shutil

from forest_model.bag import BagWriter
from forest_model.bag.schema import PodBin, PodStowRecord
from forest_model.evaluation.closed_loop import seeded
from forest_model.evaluation.pod import INDUCT, ITEMS, POD_TAG, RENDER, PodConfig, build_pod

#: stamps: pod stows 14 s apart from this one (a stow's 10 s plus the robot's return).
BASE_STAMP_NS = 1_960_000_000_000_000_000
SPACING_NS = 14_000_000_000


def pod_stow(cfg: PodConfig, pod: int) -> PodStowRecord:
    """The pod's first stow: its first item (the first of its stream that some bin's opening
    admits) and every bin, observed at version 0 as the pod protocol observes them."""
    cfg = replace(cfg, bins=4 + pod % 5)
    eng, cell, worlds = build_pod(cfg, pod)
    try:
        items = seeded(cfg.seed, POD_TAG, pod, ITEMS)
        for _ in range(50):
            spec = eng.sample_item(items, cell)
            if any(spec.width_m < w.bin.width_m and spec.height_m < w.bin.height_m
                   for w in worlds):
                break
        induct = eng.render_induct(worlds[0], spec, seeded(cfg.seed, POD_TAG, pod, 0, INDUCT),
                                   cell)
        bins = []
        for b, world in enumerate(worlds):
            rgb, labels, _ = eng.render_bin(world, cfg.height_px,
                                            seeded(cfg.seed, POD_TAG, pod, b, 0, RENDER), {},
                                            cell)
            bins.append(PodBin(f'pod{pod}-bin{b}', rgb, labels, float(world.bin.width_m),
                               float(world.bin.height_m)))
    finally:
        for w in worlds:
            eng.close(w)
    return PodStowRecord(f'pod-{cfg.seed}-{pod}-0', f'pod-{cfg.seed}-{pod}',
                         BASE_STAMP_NS + pod * SPACING_NS, induct, spec.props, bins)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, required=True, help='bag directory (replaced)')
    parser.add_argument('--seed', type=int, default=6000)
    parser.add_argument('--pods', type=int, default=6)
    parser.add_argument('--height', type=int, default=64, help='bin image height (px)')
    parser.add_argument('--engine', default='pymunk', choices=('pymunk', 'bullet'))
    args = parser.parse_args(argv)
    cfg = PodConfig(seed=args.seed, height_px=args.height, engine=args.engine)
    cfg.validate()
    if args.out.exists():
        shutil.rmtree(args.out)
    with BagWriter(args.out) as writer:
        for pod in range(args.pods):
            record = pod_stow(cfg, pod)
            writer.write_pod_stow(record)
            print(f'{record.stow_id}: {len(record.bins)} bins, widths '
                  f'{[round(b.bin_width_m, 3) for b in record.bins]}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
