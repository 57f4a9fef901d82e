# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""build-dataset throughput: simulated bags -> sample cache at the default resolution.

    .venv/bin/python bench/bench_stage1.py [--events 240] [--workers 2]
"""

from __future__ import annotations

import argparse
from pathlib import Path
import tempfile
import time

from forest_model.bag import BagWriter
from forest_model.sim.generate import generate_events
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.dataset import build_dataset


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--events', type=int, default=240, help='events in total')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        bags = []
        per_bag = args.events // args.workers
        for k in range(args.workers):
            path = Path(tmp) / f'bag{k}'
            with BagWriter(path) as writer:
                for ev in generate_events(per_bag, 300 + k, progress=False):
                    writer.write_event(ev)
            bags.append(path)
        config = Stage1Config()
        for workers in sorted({1, args.workers}):
            rates = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                s = build_dataset(bags, Path(tmp) / 'cache', config, workers=workers,
                                  force=True, progress=False)
                rates.append(s.events / (time.perf_counter() - t0))
            rates.sort()
            median = rates[len(rates) // 2]
            print(f'build-dataset R={config.resolution} workers={workers}: {s.events} events, '
                  f'kept {s.kept}, median {median:.1f} events/s '
                  f'(min {rates[0]:.1f}, max {rates[-1]:.1f})')
        t0 = time.perf_counter()
        s = build_dataset(bags, Path(tmp) / 'cache', config, workers=args.workers,
                          progress=False)
        print(f'unchanged re-run: reused={s.reused} in {time.perf_counter() - t0:.3f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
