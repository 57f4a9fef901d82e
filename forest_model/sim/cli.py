# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest sim`: generate simulated stow events into an MCAP bag (and an ARMBench folder)."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from forest_model.errors import InvalidInputError
from forest_model.sim.engines import ENGINE_FAMILIES
from forest_model.sim.generate import SimConfig, phenomenon_rates, write_events

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `forest sim`."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.description = (
        'Generate simulated stow events into a rosbag2 MCAP bag, from one of two stow worlds\n'
        '(--engine): pymunk, a frontal-plane bin in 2D rendered flat; bullet, a 3D pod bin on\n'
        'PyBullet seen through a perspective bin camera (rectified to the opening) and a\n'
        'top-down induct camera at 300 px/m (describe it with --induct-px-per-m 300).\n'
        'Deterministic per --seed whatever --workers is (each bin has its own seed).\n'
        'With --armbench-dir also writes our ASSUMED ARMBench-style layout\n'
        '(Stows/<stow-id>/{PreStowRGB.jpg, PostStowRGB.jpg, InductRGB.jpg, annotation.json,\n'
        'PreStowMasks.png, PostStowMasks.png}); Amazon has not published the real one,\n'
        'see bags/README.md and `forest armbench2bag --help`.')
    parser.add_argument('--events', type=int, required=True, help='number of stow events')
    parser.add_argument('--out', type=Path, required=True,
                        help='bag directory to create (metadata.yaml + <name>.mcap)')
    parser.add_argument('--seed', type=int, default=0, help='generation seed (default 0)')
    parser.add_argument('--workers', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--chain-min', type=int, default=1,
                        help='shortest multi-stow chain per bin (default 1)')
    parser.add_argument('--chain-max', type=int, default=5,
                        help='longest multi-stow chain per bin (default 5)')
    parser.add_argument('--height', type=int, default=256, help='bin image height in px')
    parser.add_argument('--engine', default='pymunk', choices=sorted(ENGINE_FAMILIES),
                        help='the stow world: pymunk (default) or bullet (bags/README.md)')
    parser.add_argument('--world', default='base',
                        choices=sorted({n for f in ENGINE_FAMILIES.values() for n in f}),
                        help='world family of the engine each bin is drawn from (default '
                             'base, fixed values; randomized: the training family; unseen: the '
                             'held-out family; pymunk unseen has its induct camera at 320 '
                             'px/m; see bags/README.md)')
    parser.add_argument('--branches', type=int, default=1, metavar='K',
                        help='outcomes per pre-stow state (default 1: the stow that happened). '
                             'K > 1 adds up to K - 1 counterfactual branches: candidate intents '
                             'of the planner executed from the same saved state with noise of '
                             'their own, each a stow event of its own on /stow/branch with a '
                             'group id; every branch is repeated once with independent noise '
                             '(bags/README.md "Branched stows"). --events counts every branch')
    parser.add_argument('--armbench-dir', type=Path, default=None,
                        help='also write the ARMBench-style directory here')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def _check(args: argparse.Namespace) -> None:
    """InvalidInputError naming the first option out of range."""
    if args.events < 1:
        raise InvalidInputError(f'--events: must be >= 1, got {args.events}')
    if not 1 <= args.chain_min <= args.chain_max:
        raise InvalidInputError(f'--chain-min/--chain-max: need 1 <= min <= max, got '
                                f'{args.chain_min}, {args.chain_max}')
    if args.height < 16:
        raise InvalidInputError(f'--height: must be >= 16, got {args.height}')
    if args.workers < 1:
        raise InvalidInputError(f'--workers: must be >= 1, got {args.workers}')
    if not 1 <= args.branches <= 16:
        raise InvalidInputError(f'--branches: must be in 1..16, got {args.branches}')
    if args.out.exists():
        raise InvalidInputError(f'--out: {args.out} exists already')


def run(args: argparse.Namespace) -> int:
    """Entry point of `forest sim`."""
    _check(args)
    config = SimConfig(height_px=args.height, chain_min=args.chain_min,
                       chain_max=args.chain_max, family=args.world, engine=args.engine,
                       branches=args.branches)
    summary = write_events(args.out, args.events, args.seed, config, workers=args.workers,
                           progress=not args.no_progress, armbench_dir=args.armbench_dir)
    rates = phenomenon_rates(summary)
    modes = Counter(int(e.intent.mode) for e in summary)
    groups = {e.branch.group_id for e in summary if e.branch is not None}
    branched = f', {len(groups)} branched states' if groups else ''
    print(f'wrote {len(summary)} events ({modes[0]} direct, {modes[1]} sweep) in '
          f'{len({e.bin_id for e in summary})} bins{branched} -> {args.out}')
    print('phenomena: ' + ', '.join(f'{k} {v:.1%}' for k, v in rates.items()))
    return 0
