# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Multi-stow chains of simulated stow events, deterministic per (seed, bin index)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from functools import partial
import multiprocessing as mp

import numpy as np
from tqdm import tqdm

from forest_model.sim.catalogue import sample_bin, sample_item
from forest_model.sim.family import BASE, CellSetting, draw_cell, family
from forest_model.sim.planner import plan_intent
from forest_model.sim.render import render_bin, render_induct
from forest_model.sim.world import CM, PhysicsConfig, StowWorld
from forest_model.types import GroundTruth, StowEvent

__all__ = ['PHENOMENA', 'SimConfig', 'branch_outcomes', 'cell_physics', 'fill_bin',
           'generate_events', 'phenomenon_rates', 'simulate_bin', 'world_pieces']

#: Outcome flags recorded in StowEvent.extras['phenomena'] (plus 'failed' = not success).
PHENOMENA = ('tipping', 'sliding', 'leaning', 'multi_shift', 'failed')
#: 2026-01-01T00:00:00Z; every generated stamp is after it.
EPOCH_NS = 1_767_225_600 * 1_000_000_000


@dataclass(frozen=True)
class SimConfig:
    """Generation settings; ``family`` names the world family (sim/family.py) each bin's
    cell is drawn from."""

    height_px: int = 256
    chain_min: int = 1
    chain_max: int = 5
    world: PhysicsConfig = PhysicsConfig()
    family: str = 'base'

    def __post_init__(self):
        family(self.family)  # a clear error for an unknown name


def cell_physics(cell: CellSetting, physics: PhysicsConfig) -> PhysicsConfig:
    """The physics and actuation settings of a cell, on top of ``physics``."""
    if cell == BASE:
        return physics
    return replace(physics, place_sigma=cell.place_sigma, angle_sigma_deg=cell.angle_sigma_deg,
                   plank_speed=cell.plank_speed, elasticity=cell.elasticity,
                   soft_stiffness=cell.soft_stiffness, wall_spring=cell.wall_spring,
                   release_gap_cm=cell.release_gap_cm, plank_friction=cell.plank_friction)


def world_pieces(world: StowWorld) -> list[tuple[int, object, list]]:
    """Render input: per item (uid, spec, [(x, y, angle, pw, ph, tex_x0, tex_y0)]) in cm."""
    out = []
    for it in world.items:
        w, h = it.spec.width_m * CM, it.spec.height_m * CM
        n = len(it.bodies)
        plist = []
        for k, b in enumerate(it.bodies):
            if n == 1:
                tx0, ty0 = 0.0, 0.0
            elif w >= h:
                tx0, ty0 = k * it.piece_w, 0.0
            else:
                tx0, ty0 = 0.0, h - (k + 1) * it.piece_h
            plist.append((float(b.position.x), float(b.position.y), float(b.angle),
                          it.piece_w, it.piece_h, tx0, ty0))
        out.append((it.uid, it.spec, plist))
    return out


def fill_bin(world: StowWorld, rng: np.random.Generator, cell: CellSetting = BASE) -> None:
    """Pre-existing items of the cell: dropped into free gaps until the target fill
    fraction (0.05 to the cell's fill_max)."""
    target = rng.uniform(0.05, cell.fill_max) * world.W
    for _ in range(14):
        occupied = sum(b - a for a, b in world.occupied_intervals())
        if occupied >= target:
            break
        spec = sample_item(rng, cell)
        if spec.height_m * CM > world.H - 1.0:
            continue
        w = spec.width_m * CM + 0.4
        fits = [g for g in world.free_gaps() if g[1] - g[0] >= w]
        if not fits:
            continue
        g0, g1 = fits[int(rng.integers(len(fits)))]
        # Workers push items against a wall or a neighbour most of the time.
        side = rng.random()
        x = (g0 + w / 2 if side < 0.35 else g1 - w / 2 if side < 0.7
             else rng.uniform(g0 + w / 2, g1 - w / 2))
        item = world.add_item(spec, x / CM, (spec.height_m * CM / 2 + 0.3) / CM,
                              float(np.radians(rng.normal(0, 2))))
        world.settle()
        x0, _, x1, y1 = world.item_extent(item)
        if x0 < -1 or x1 > world.W + 1 or y1 > world.H:
            world.remove_item(item)
    world.settle()


def simulate_bin(seed: int, bin_index: int, config: SimConfig = SimConfig()
                 ) -> list[StowEvent]:
    """One bin's chain of 1..chain_max stows; the chain ends early after a failed stow.

    Stamps are offsets (ns) from the chain start; generate_events makes them absolute.
    """
    return _chain(seed, bin_index, config)


def branch_outcomes(seed: int, bin_index: int, step: int, n: int,
                    config: SimConfig = SimConfig()) -> list[StowEvent]:
    """``n`` outcomes of stow ``step`` of a bin's chain, all from the same pre-stow state.

    The chain is replayed exactly up to that stow; then the world is reset to its pre-stow
    snapshot before each outcome and the stow runs with fresh execution noise (release
    error, angle). The events share pre-stow images, intent and item, and differ only in
    what the physics did: the spread between them is the part of a stow's outcome that no
    observation predicts. Empty when the chain ends before ``step``.
    """
    return _chain(seed, bin_index, config, branch=(int(step), int(n)))


def _chain(seed: int, bin_index: int, config: SimConfig,
           branch: tuple[int, int] | None = None) -> list[StowEvent]:
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(bin_index)]))
    cell = draw_cell(config.family, seed, bin_index)
    bin_spec = sample_bin(rng, cell)
    world = StowWorld(bin_spec, config=cell_physics(cell, config.world))
    fill_bin(world, rng, cell)
    length = int(rng.integers(config.chain_min, config.chain_max + 1))
    bin_id = f'bin-{seed}-{bin_index:06d}'
    textures: dict = {}
    events: list[StowEvent] = []
    stamp = 0
    for step in range(length):
        spec = sample_item(rng, cell)
        intent = plan_intent(world, spec, rng, cell)
        pre_rgb, pre_labels, pre_of = render_bin(bin_spec, world_pieces(world), config.height_px,
                                                 rng, textures=textures, cell=cell)
        induct = render_induct(spec, rng, cell)

        pre = (pre_rgb, pre_labels, pre_of, induct)
        stow_id = f'stow-{seed}-{bin_index:06d}-{step}'
        if branch is not None and step == branch[0]:
            snap = world.snapshot()
            outcomes = []
            for b in range(branch[1]):
                world.restore(snap)
                b_rng = np.random.default_rng(np.random.SeedSequence(
                    [int(seed), int(bin_index), step, b]))
                outcomes.append(_stow(world, spec, intent, pre, b_rng, textures, config, cell,
                                      f'{stow_id}-b{b}', bin_id, stamp, step))
            return outcomes
        events.append(_stow(world, spec, intent, pre, rng, textures, config, cell, stow_id,
                            bin_id, stamp, step))
        stamp += int(rng.integers(12_000, 16_001)) * 1_000_000
        if not events[-1].success:
            break
    return [] if branch is not None else events


def _stow(world: StowWorld, spec, intent, pre: tuple, rng: np.random.Generator,
          textures: dict, config: SimConfig, cell: CellSetting, stow_id: str, bin_id: str,
          stamp: int, step: int) -> StowEvent:
    """Execute one stow in ``world`` and render its post-stow state into a StowEvent."""
    pre_rgb, pre_labels, pre_of, induct = pre
    bin_spec = world.bin
    outcome, item = world.execute(intent, spec, rng)
    post_rgb, post_labels, post_of = render_bin(bin_spec, world_pieces(world), config.height_px,
                                                rng, textures=textures, cell=cell)
    by_pre = {lab: uid for uid, lab in pre_of.items()}
    gt = GroundTruth(
        post_label_of_pre=np.array([post_of.get(by_pre[i + 1], 0)
                                    for i in range(len(pre_of))], dtype=np.uint16),
        new_item_post_label=int(post_of.get(item.uid, 0)))
    phen = dict(outcome.phenomena, failed=not outcome.success)
    return StowEvent(
        stow_id=stow_id, bin_id=bin_id, stamp_ns=stamp,
        intent=intent, props=spec.props, bin_width_m=bin_spec.width_m,
        bin_height_m=bin_spec.height_m, pre_rgb=pre_rgb, post_rgb=post_rgb,
        induct_rgb=induct, pre_labels=pre_labels, post_labels=post_labels,
        success=outcome.success, lo_before_m=float(np.float32(outcome.lo_before_m)),
        lo_after_m=float(np.float32(outcome.lo_after_m)), ground_truth=gt,
        extras={'phenomena': phen, 'moved': outcome.moved, 'reason': outcome.reason,
                'kind': spec.kind, 'chain_step': step, 'family': config.family})


def generate_events(n_events: int, seed: int, *, config: SimConfig = SimConfig(),
                    workers: int = 1, progress: bool = True) -> Iterator[StowEvent]:
    """Yield exactly n_events events of bins 0, 1, 2, ... of ``seed`` (any worker count).

    Bins follow each other in time: a bin's chain starts 20-60 s after the previous bin's
    last stow, so log times increase in yield order.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 2**31 - 1]))
    # One day per seed value, modulo 4096 days: builtin_interfaces/Time.sec is int32, so
    # stamps must stay before 2038 (4096 days after EPOCH leaves ~300 days for the events).
    t0 = EPOCH_NS + int(seed) % 4096 * 86_400 * 1_000_000_000
    count, next_bin = 0, 0
    fn = partial(simulate_bin, int(seed), config=config)
    pool = mp.get_context('spawn').Pool(workers) if workers > 1 else None
    bar = tqdm(total=n_events, unit='event', desc='forest sim', disable=not progress)
    try:
        while count < n_events:
            batch = range(next_bin, next_bin + max(4 * workers, 8))
            next_bin = batch.stop
            chains = pool.imap(fn, batch) if pool else map(fn, batch)
            for chain in chains:
                for ev in chain:
                    if count >= n_events:
                        break
                    ev.stamp_ns += t0
                    yield ev
                    count += 1
                    bar.update(1)
                if chain:
                    t0 = chain[-1].stamp_ns + int(rng.integers(20_000, 60_001)) * 1_000_000
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()


def phenomenon_rates(events: list[StowEvent]) -> dict[str, float]:
    """Fraction of events showing each phenomenon (multi_shift: of sweep events)."""
    out = {}
    sweeps = [e for e in events if int(e.intent.mode) == 1]
    for name in PHENOMENA:
        pool = sweeps if name == 'multi_shift' else events
        out[name] = float(np.mean([e.extras['phenomena'][name] for e in pool])) if pool else 0.0
    out['sweep_fraction'] = len(sweeps) / max(len(events), 1)
    return out
