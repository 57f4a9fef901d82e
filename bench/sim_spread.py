# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The simulator's outcome spread: what any model can score on forest eval's N-IoU / O-IoU.

Replays every stow of the first --bins bins of a seed --outcomes times from the same
pre-stow state with fresh execution noise (forest_model.evaluation.spread) and prints, per
mode, the pairwise and medoid ceilings next to copy-paste + gravity on the same outcomes.

  .venv/bin/python bench/sim_spread.py [--seed 2000] [--bins 200] [--outcomes 4] [--workers 2]
      [--engine pymunk|bullet] [--world base|randomized|unseen]

The induct camera is read at the world family's own scale (pymunk 400 or 320, bullet 300).
"""

from __future__ import annotations

import argparse
import json
import time

from forest_model.evaluation.spread import outcome_spread, spread_table
from forest_model.sim.engines import families_of
from forest_model.sim.generate import SimConfig
from forest_model.stage1.build import Stage1Config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seed', type=int, default=2000, help='sim seed (2000: the test set)')
    ap.add_argument('--bins', type=int, default=200)
    ap.add_argument('--outcomes', type=int, default=4, help='replays per stow')
    ap.add_argument('--height', type=int, default=64, help='rendered bin height in pixels')
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--engine', default='pymunk', help='pymunk (default) or bullet')
    ap.add_argument('--world', default='base', help="the engine's world family (default base)")
    ap.add_argument('--json', help='also write the table here')
    args = ap.parse_args()
    t0 = time.perf_counter()
    px_m = families_of(args.engine)[args.world].induct_px_per_m
    sim = SimConfig(height_px=args.height, engine=args.engine, family=args.world)
    spreads = outcome_spread(args.seed, args.bins, n=args.outcomes, sim=sim,
                             stage1=Stage1Config(induct_px_per_m=px_m), workers=args.workers)
    table = spread_table(spreads)
    print(f'{args.engine} {args.world}, seed {args.seed}, {args.bins} bins, {len(spreads)} '
          f'stows, {args.outcomes} outcomes each, {time.perf_counter() - t0:.0f} s')
    print('| mode | stows | N-IoU pairwise | N-IoU medoid | N-IoU CP+G | '
          'O-IoU pairwise | O-IoU medoid | O-IoU CP+G |')
    print('|---|---|---|---|---|---|---|---|')
    for mode, row in sorted(table.items()):
        print(f"| {mode} | {row['stows']} | {row['pairwise_n_iou']:.3f} | "
              f"{row['medoid_n_iou']:.3f} | {row['cp_gravity_n_iou']:.3f} | "
              f"{row['pairwise_o_iou']:.3f} | {row['medoid_o_iou']:.3f} | "
              f"{row['cp_gravity_o_iou']:.3f} |")
    if args.json:  # the table, and every stow's scores (for intervals over bins)
        stows = [{'stow_id': s.stow_id, 'mode': s.mode, 'scores': s.scores} for s in spreads]
        with open(args.json, 'w') as f:
            json.dump({**table, 'stows': stows}, f, indent=2)


if __name__ == '__main__':
    main()
