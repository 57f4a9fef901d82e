# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Benchmark the world model on CPU: prediction latency, training samples/s of the packed
attention variants, achieved FLOP/s during sampling against the measured fp32 and bf16
matmul peaks; every row at each --precision side by side (default fp32 and auto, which is
bf16 on a CPU with AMX or AVX512-BF16).

  .venv/bin/python bench/bench_world.py [--checkpoint PT] [--cache CACHE] [--threads N]
      [--latency-only] [--candidates K ...] [--samples N ...] [--steps T]
      [--precision fp32 auto bf16] [--layouts]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

from forest_model.stage1.cache import SampleCache
from forest_model.types import StowIntent, StowMode
from forest_model.world.batch import LatentStow, StowBatch, collate
from forest_model.world.config import preset
from forest_model.world.diffusion import DiffusionSchedule
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.placement import FEATURES, PlacementConfig, PlacementNet
from forest_model.world.precision import (
    FP32,
    PRECISIONS,
    Precision,
    bf16_hardware,
    resolve_precision,
)
from forest_model.world.vae import MaskVAE

#: Slot counts (new item + pre-existing items) of 495 samples (every 10th) of the sim cache
#: built by forest_model/train/make_checkpoint.sh (seeds 101, 102); --cache recomputes it.
SIM_SLOT_COUNTS = {2: 78, 3: 131, 4: 95, 5: 86, 6: 59, 7: 31, 8: 7, 9: 5, 10: 1, 12: 2}


def median_time(fn, repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def matmul_peak(n: int = 1024, repeats: int = 10, dtype: torch.dtype = torch.float32
                ) -> float:
    """Measured matmul FLOP/s (median) in dtype."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    return 2 * n ** 3 / median_time(lambda: a @ b, repeats, warmup=3)


def _inputs(r: int, n_pre: int):
    pre = np.zeros((n_pre + 1, r, r), bool)
    w = r // (n_pre + 2)
    for k in range(1, n_pre + 1):
        pre[k, r // 3:, k * w:k * w + w - 2] = True
    rgb = np.random.default_rng(0).integers(0, 256, (r, r, 3), dtype=np.uint8)
    item = np.zeros((r, r), bool)
    item[r // 4:3 * r // 4, r // 2 - 4:r // 2 + 4] = True
    return pre, rgb, item, np.array([1, 0, 1, 1, 0, 0], np.float32)


def _intents(k: int) -> list[StowIntent]:
    out = []
    for i in range(k):
        x = 0.05 + 0.1 * i
        if i % 2:
            out.append(StowIntent(StowMode.SWEEP_INSERT, (x, 0.2, x + 0.15, 1.0),
                                  (x, 0.3, 1.0, 1.0)))
        else:
            out.append(StowIntent(StowMode.DIRECT_INSERT, (x, 0.2, x + 0.15, 1.0)))
    return out


def _slot_counts(cache: str | None) -> dict[int, int]:
    if not cache:
        return SIM_SLOT_COUNTS
    c = SampleCache(cache)
    counts: dict[int, int] = {}
    for i in range(0, len(c), max(1, len(c) // 500)):
        n = c[i].n_slots
        counts[n] = counts.get(n, 0) + 1
    return counts


def _random_stows(cfg, counts: dict[int, int], n: int, seed: int) -> list[LatentStow]:
    rng = np.random.default_rng(seed)
    sizes = rng.choice(list(counts), size=n, p=np.array(list(counts.values())) / sum(
        counts.values()))
    c, h, r = cfg.latent_channels, cfg.latent_size, cfg.resolution
    return [LatentStow(rng.standard_normal((s - 1, c, h, h)).astype(np.float32),
                       rng.standard_normal((c, h, h)).astype(np.float32),
                       rng.integers(0, 256, (r, r, 3), dtype=np.uint8),
                       np.zeros(6, np.float32),
                       np.array([0, .1, .2, .3, 1, 0, 0, 0, 0], np.float32),
                       rng.standard_normal((s, c, h, h)).astype(np.float32))
            for s in sizes]


def packed_loss(dit: ForestDiT, batch: StowBatch, schedule, t, noise, mode='grouped'):
    x_t = schedule.add_noise(batch.post, noise,
                             t.repeat_interleave(torch.tensor(batch.n_slots)))
    return F.mse_loss(dit(x_t, t, dit.context(batch, mode)).float(), noise)


def bench_training(cfg, counts, batch_size: int, steps: int,
                   precision: Precision = FP32, kinds=('grouped', 'mask', 'loop')
                   ) -> dict[str, float]:
    torch.manual_seed(0)
    dit = ForestDiT(cfg)
    opt = torch.optim.AdamW(dit.parameters(), lr=1e-4)
    schedule = DiffusionSchedule(cfg.diffusion_steps)
    pools = [_random_stows(cfg, counts, batch_size, seed) for seed in range(steps)]
    g = torch.Generator().manual_seed(0)
    results = {}

    def run(kind):
        def one(stows):
            batch = collate(stows, max_slots=cfg.max_slots, generator=g)
            t = torch.randint(0, cfg.diffusion_steps, (batch.size,), generator=g)
            noise = torch.randn(batch.post.shape, generator=g)
            with precision.autocast():
                loss = packed_loss(dit, batch, schedule, t, noise, kind)
            opt.zero_grad()
            loss.backward()
            opt.step()
        one(pools[0])
        times = []
        for stows in pools:
            t0 = time.perf_counter()
            one(stows)
            times.append(time.perf_counter() - t0)
        return batch_size / statistics.median(times)

    for kind in kinds:
        results[kind] = run(kind)
    return results


def interleaved(fns: dict, rounds: int, repeats: int) -> dict[str, float]:
    """Median seconds per call of each fn, the fns taking turns round by round (so that a
    machine whose speed drifts treats them alike)."""
    per = {name: [] for name in fns}
    for fn in fns.values():
        fn()
    for _ in range(rounds):
        for name, fn in fns.items():
            per[name].append(median_time(fn, repeats, warmup=0))
    return {name: statistics.median(v) for name, v in per.items()}


def layout_rows(model: WorldModel, pre, rgb, item, props, args) -> None:
    """The shipped channels-last convolutions against a copy converted to contiguous NCHW:
    the VAE decoder and encoder, the placement U-Net and a whole prediction, side by side."""
    nchw = copy.deepcopy(model)
    for net in (nchw.vae, nchw.placement):
        if net is not None:
            net.to(memory_format=torch.contiguous_format)
    r = model.config.resolution
    latents = torch.randn(512, model.config.vae.latent_channels, r // 8, r // 8)
    masks = torch.rand(32, r, r) > 0.5
    planes = torch.rand(8, len(FEATURES), r, r)
    rows = {'VAE decode, 512 latents': lambda m: m.vae.decode(latents),
            'VAE encode, 32 masks': lambda m: m.vae.encode(masks)}
    if model.placement is not None:
        rows['placement U-Net, batch 8'] = lambda m: m.placement(planes)
    for k in args.candidates:
        intents = _intents(k)
        rows[f'predict {k} x {args.samples[-1]} x {args.steps}'] = (
            lambda m, i=intents: m.predict(pre, rgb, item, props, i, steps=args.steps,
                                           samples=args.samples[-1]))
    with torch.no_grad():
        for name, fn in rows.items():
            t = interleaved({'nchw': lambda f=fn: f(nchw), 'cl': lambda f=fn: f(model)},
                            rounds=5, repeats=max(1, args.repeats // 2))
            print(f'layout, {name}: channels-last (shipped) {t["cl"] * 1e3:.1f} ms, contiguous '
                  f'NCHW {t["nchw"] * 1e3:.1f} ms ({t["nchw"] / t["cl"]:.2f}x)')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--checkpoint', help='world checkpoint (default: random cpu preset; '
                        'timings do not depend on the weights)')
    parser.add_argument('--cache', help='sample cache for the slot-count distribution')
    parser.add_argument('--threads', type=int, default=0,
                        help="torch threads (default 0: torch's own, one per core)")
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--latency-only', action='store_true',
                        help='only the prediction latency rows (no training benchmark)')
    parser.add_argument('--candidates', type=int, nargs='+', default=[1, 8],
                        help='K values of the prediction latency rows (default 1 8)')
    parser.add_argument('--samples', type=int, nargs='+', default=[1],
                        help='samples per candidate of the latency rows (default 1)')
    parser.add_argument('--steps', type=int, default=50,
                        help='diffusion steps of the latency rows (default 50)')
    parser.add_argument('--train-steps', type=int, default=6)
    parser.add_argument('--batch-size', type=int, default=64,
                        help='stows per training step (default 64, as the shipped run)')
    parser.add_argument('--n-pre', type=int, default=3,
                        help='pre-existing items in the latency request (default 3, the '
                             'median of the sim cache)')
    parser.add_argument('--layouts', action='store_true',
                        help='also the convolutions in channels-last (shipped) against '
                             'contiguous NCHW, interleaved in this process')
    parser.add_argument('--precision', nargs='+', default=['fp32', 'auto'], choices=PRECISIONS,
                        help='latency and training rows at each precision, side by side '
                             '(default fp32 auto)')
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.checkpoint:
        model = WorldModel.load(args.checkpoint)
    else:
        cfg = preset('cpu')
        torch.manual_seed(0)
        placement = PlacementNet(PlacementConfig(cfg.resolution)) if cfg.learned_prior else None
        model = WorldModel(cfg, ForestDiT(cfg), MaskVAE(cfg.vae), placement=placement)
    cfg = model.config
    precisions = [resolve_precision(p) for p in args.precision]
    print(f'# bench_world: {model.name}, threads={torch.get_num_threads()}, '
          f'DiT {sum(p.numel() for p in model.dit.parameters()) / 1e6:.2f} M params; '
          f'precisions: {", ".join(p.describe() for p in precisions)}')
    peaks = {'fp32': matmul_peak(), 'bf16': matmul_peak(dtype=torch.bfloat16)}
    native, why = bf16_hardware()
    print(f'matmul peak (1024^3, median): fp32 {peaks["fp32"] / 1e9:.1f} GFLOP/s, bf16 '
          f'{peaks["bf16"] / 1e9:.1f} GFLOP/s ({"native" if native else "emulated"}: {why})')
    pre, rgb, item, props = _inputs(cfg.resolution, args.n_pre)
    for k in args.candidates:
        for n in args.samples:
            intents = _intents(k)
            for prec in precisions:
                model.precision = prec

                def call(i=intents, n=n):
                    return model.predict(pre, rgb, item, props, i, steps=args.steps,
                                         samples=n)
                lat = median_time(call, args.repeats)
                with FlopCounterMode(display=False) as fc:
                    call()
                flops = fc.get_total_flops()
                rate = flops / lat
                print(f'predict {args.steps} steps, {k} candidate(s) x {n} sample(s), '
                      f'S={args.n_pre + 1}, {prec.describe()}: median {lat * 1e3:.0f} ms; '
                      f'{flops / 1e9:.2f} GFLOP -> {rate / 1e9:.1f} GFLOP/s = '
                      f'{100 * rate / peaks["fp32"]:.0f}% of the fp32 matmul peak, '
                      f'{100 * rate / peaks["bf16"]:.0f}% of the bf16 peak')
    if args.layouts:
        layout_rows(model, pre, rgb, item, props, args)
    if args.latency_only:
        return 0
    counts = _slot_counts(args.cache)
    mean_s = sum(k * v for k, v in counts.items()) / sum(counts.values())
    for prec in precisions:
        kinds = ('grouped', 'mask', 'loop') if prec is precisions[0] else ('grouped',)
        res = bench_training(cfg, counts, args.batch_size, args.train_steps, prec, kinds)
        print(f'training, batch {args.batch_size}, slot counts of the sim cache (mean '
              f'{mean_s:.2f}), {prec.describe()}, median samples/s: packed (grouped) '
              f'{res["grouped"]:.1f}' + (f', packed with block-diagonal mask {res["mask"]:.1f}, '
                                         f'per-stow loop {res["loop"]:.1f}'
                                         if 'mask' in res else ''))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
