# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Evaluation benchmarks: baseline events/s and DLO predictor latency (batch 1 and 8)."""

from __future__ import annotations

import argparse
from pathlib import Path
import statistics
import sys
import tempfile
import time

import torch

from forest_model.checkpoints import default_dlo_path
from forest_model.dlo import DloPredictor
from forest_model.geometry import copy_paste, copy_paste_gravity
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.dataset import build_dataset

REPO = Path(__file__).resolve().parents[1]


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--bag', default=str(REPO / 'bags' / 'sample_test'))
    parser.add_argument('--dlo', help='DLO predictor (default: the shipped one)')
    parser.add_argument('--repeats', type=int, default=30)
    args = parser.parse_args(argv)

    torch.set_num_threads(2)
    with tempfile.TemporaryDirectory() as tmp:
        build_dataset([args.bag], tmp, progress=False)
        samples = list(SampleCache(tmp))
    for name, fn in (('copy_paste', copy_paste), ('cp_gravity', copy_paste_gravity)):
        t0 = time.perf_counter()
        for _ in range(5):
            for s in samples:
                fn(s.pre_slots, s.item, s.intent)
        rate = 5 * len(samples) / (time.perf_counter() - t0)
        print(f'{name}: {rate:.0f} events/s ({len(samples)} events x 5)')
    path = Path(args.dlo) if args.dlo else default_dlo_path()
    if not path.is_file():
        print(f'dlo: no predictor at {path}, latency not measured')
        return 0
    dlo = DloPredictor.load(path)
    s = max(samples, key=lambda s: s.n_slots)
    one = _median_ms(lambda: dlo.predict(s.pre_rgb, s.pre_slots, s.post_slots), args.repeats)
    eight = _median_ms(lambda: dlo.predict_batch([s.pre_rgb] * 8, [s.pre_slots] * 8,
                                                 [s.post_slots] * 8), args.repeats)
    print(f'dlo ({dlo.cfg.encoder} encoder, {s.n_slots} slots): median {one:.1f} ms batch 1, '
          f'{eight:.1f} ms batch 8 ({eight / 8:.1f} ms per candidate)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
