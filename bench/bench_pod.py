# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Benchmark a pod decision on CPU: every candidate of every bin of a simulated pod at the
planner's sampling, in one batched ``ForesightEngine.predict_pod`` call and, side by side,
one ``predict`` call per bin; then the choice (``planning.choose_pod``). Prints medians.

  forest bench pod [-- --bins 8 --candidates 8 --repeats 15 --threads 2]
  .venv/bin/python bench/bench_pod.py [--bins B] [--candidates K] [--repeats N]

The pod is pod 0 of the pymunk pod protocol's validation seed (6000): B bins, each with its
planner candidates (the first K: ``--positions`` direct inserts and ``--sweeps`` sweeps).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.evaluation.pod import PodConfig, build_pod_policies, run_pod
from forest_model.online.engine import ForesightEngine
from forest_model.online.pod_inputs import pod_values
from forest_model.planning import PLANNER, Objective, choose_pod


def pod_views(bins: int, positions: int, sweeps: int):
    """The views of the pod's first decision (every bin that can take the item)."""
    seen = {}

    def first(state):
        seen.setdefault('views', state.views)
        return build_pod_policies(['heuristic_best_fit'])['heuristic_best_fit'](state)
    run_pod(PodConfig(pods=1, bins=bins, budget=1, positions=positions, sweeps=sweeps), 0,
            'first', first)
    return seen['views']


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bins', type=int, default=8)
    parser.add_argument('--positions', type=int, default=PLANNER.positions)
    parser.add_argument('--sweeps', type=int, default=PLANNER.sweeps)
    parser.add_argument('--repeats', type=int, default=15)
    parser.add_argument('--threads', type=int, default=torch.get_num_threads())
    parser.add_argument('--steps', type=int, default=PLANNER.steps)
    parser.add_argument('--samples', type=int, default=PLANNER.samples)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    engine = ForesightEngine.load(default_world_model_path(), dlo_path=default_dlo_path())
    views = pod_views(args.bins, args.positions, args.sweeps)
    queries, intents = [v.query for v in views], [v.candidates for v in views]
    k = sum(len(i) for i in intents)
    objective = Objective(dlo='capacity')

    def pod_call():
        preds = engine.predict_pod(queries, intents, steps=args.steps, samples=args.samples,
                                   seed=0)
        values = pod_values(objective, [q.pre_labels for q in queries],
                            [[p.label_image for p in per] for per in preds],
                            [q.bin_width_m for q in queries],
                            [[p.dlo_m for p in per] for per in preds],
                            [[p.dlo_geometric_m for p in per] for per in preds])
        choose_pod(intents, values['learned'], [[p.confidence for p in per] for per in preds],
                   dlo_capacity_m=values['capacity'], objective=objective)

    def per_bin_calls():
        for q, i in zip(queries, intents):
            engine.predict(q, i, steps=args.steps, samples=args.samples, seed=0)

    rows = []
    for name, fn in (('one predict_pod call + choose_pod', pod_call),
                     ('one predict call per bin', per_bin_calls)):
        fn()   # warm-up
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        rows.append((name, statistics.median(times), min(times), max(times)))
    print(f'pod decision: {len(views)} bins, K = {k} candidates, {args.steps} steps x '
          f'{args.samples} samples, {args.threads} torch thread(s), {args.repeats} repeats '
          f'after one warm-up')
    print('| call | median ms | min ms | max ms |')
    print('|---|---|---|---|')
    for name, med, lo, hi in rows:
        print(f'| {name} | {med * 1e3:.0f} | {lo * 1e3:.0f} | {hi * 1e3:.0f} |')
    print(f'ratio per-bin / batched: {rows[1][1] / rows[0][1]:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
