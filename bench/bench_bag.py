# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Bag benchmark: write and streaming-read rates in events per second (goal >= 200).

Usage: python bench/bench_bag.py [--events 300] [--height 256]
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

from forest_model.bag import BagWriter, iter_events
from forest_model.sim import SimConfig, generate_events


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--events', type=int, default=300)
    p.add_argument('--height', type=int, default=256)
    args = p.parse_args(argv)
    events = list(generate_events(args.events, 7, config=SimConfig(height_px=args.height),
                                  progress=False))
    writes, reads = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(3):
            path = Path(tmp) / f'b{rep}'
            t = time.perf_counter()
            with BagWriter(path) as w:
                for e in events:
                    w.write_event(e)
            writes.append(len(events) / (time.perf_counter() - t))
            t = time.perf_counter()
            n = sum(1 for _ in iter_events(path))
            reads.append(n / (time.perf_counter() - t))
        size = sum(f.stat().st_size for f in (Path(tmp) / 'b0').iterdir())
    print(f'bag write: {np.median(writes):.0f} events/s, read: {np.median(reads):.0f} events/s '
          f'(median of 3, {len(events)} events at {args.height} px, zstd chunks, '
          f'{size / len(events) / 1024:.0f} KiB/event; goal >= 200)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
