# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Multi-stow chains of simulated stow events, deterministic per (seed, bin index)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial
import os

import numpy as np
from tqdm import tqdm

from forest_model.armbench import write_stow_dir
from forest_model.bag import BagWriter
from forest_model.errors import InvalidInputError
from forest_model.geometry.candidates import propose_candidates
from forest_model.parallel import OrderedPool
from forest_model.sim.engines import engine, families_of
from forest_model.sim.family import draw_cell, family
from forest_model.sim.planner import plan_intent
from forest_model.sim.protocol import Engine
from forest_model.sim.pymunk.world import PhysicsConfig
from forest_model.sim.station import station_rng
from forest_model.stage1.build import prepare_pre_state
from forest_model.stage1.canonical import item_mask_from_induct
from forest_model.types import GroundTruth, StowBranch, StowEvent, StowIntent

__all__ = ['PHENOMENA', 'SimConfig', 'branch_outcomes', 'generate_events', 'phenomenon_rates',
           'simulate_bin', 'write_events']

#: Outcome flags recorded in StowEvent.extras['phenomena'] (plus 'failed' = not success).
PHENOMENA = ('tipping', 'sliding', 'leaning', 'multi_shift', 'failed')
#: 2026-01-01T00:00:00Z; every generated stamp is after it.
EPOCH_NS = 1_767_225_600 * 1_000_000_000
#: Purposes of a branched stow's seed sequences [seed, bin, step, purpose, branch]:
#: the choice of counterfactual candidates, a branch's execution and rendering, and its
#: repeat (the same intent again with independent noise, physics only).
PICK, BRANCH, REPEAT = 101, 102, 103
#: The grid the counterfactual candidates are proposed on (planner_node's).
BRANCH_GRID = 64


@dataclass(frozen=True)
class SimConfig:
    """Generation settings; ``engine`` names the physics engine (sim/engines.py) and
    ``family`` the world family of that engine each bin's cell is drawn from. ``world`` is
    the pymunk engine's physics (the bullet engine's comes from its cell)."""

    height_px: int = 256
    chain_min: int = 1
    chain_max: int = 5
    world: PhysicsConfig = PhysicsConfig()
    family: str = 'base'
    engine: str = 'pymunk'
    #: outcomes per pre-stow state (``forest sim --branches``): 1, the stow that happened
    #: only; K > 1 adds K - 1 counterfactual branches (candidate intents of the planner
    #: executed from the same saved state, bags/README.md "Branched stows").
    branches: int = 1

    def __post_init__(self):
        family(self.family, families_of(self.engine))  # a clear error for an unknown name
        if not 1 <= int(self.branches) <= 16:
            raise InvalidInputError(f'branches: expected 1..16, got {self.branches}')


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
    eng = engine(config.engine)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(bin_index)]))
    cell = draw_cell(config.family, seed, bin_index, eng.families)
    world = eng.new_world(rng, cell, config.world)
    try:
        return _run_chain(eng, world, cell, rng, seed, bin_index, config, branch)
    finally:
        eng.close(world)


def _run_chain(eng: Engine, world, cell, rng: np.random.Generator, seed: int, bin_index: int,
               config: SimConfig, branch: tuple[int, int] | None) -> list[StowEvent]:
    eng.fill_bin(world, rng, cell)
    length = int(rng.integers(config.chain_min, config.chain_max + 1))
    bin_id = f'bin-{seed}-{bin_index:06d}'
    textures: dict = {}
    events: list[StowEvent] = []
    stamp = 0
    for step in range(length):
        spec = eng.sample_item(rng, cell)
        intent = plan_intent(world, spec, rng, cell)
        pre_rgb, pre_labels, pre_of = eng.render_bin(world, config.height_px, rng, textures,
                                                     cell)
        induct = eng.render_induct(world, spec, rng, cell)
        side, dims = eng.render_station(world, spec, induct, station_rng(seed, bin_index, step),
                                        cell)
        pre = (pre_rgb, pre_labels, pre_of, induct, side, dims)
        stow_id = f'stow-{seed}-{bin_index:06d}-{step}'
        if branch is not None and step == branch[0]:
            snap = world.snapshot()
            outcomes = []
            for b in range(branch[1]):
                world.restore(snap)
                b_rng = np.random.default_rng(np.random.SeedSequence(
                    [int(seed), int(bin_index), step, b]))
                outcomes.append(_stow(eng, world, spec, intent, pre, b_rng, textures, config,
                                      cell, f'{stow_id}-b{b}', bin_id, stamp, step))
            return outcomes
        if config.branches > 1:
            events.extend(_branched(eng, world, spec, intent, pre, rng, textures, config,
                                    cell, stow_id, bin_id, stamp, (seed, bin_index, step)))
        else:
            events.append(_stow(eng, world, spec, intent, pre, rng, textures, config, cell,
                                stow_id, bin_id, stamp, step))
        stamp += int(rng.integers(12_000, 16_001)) * 1_000_000
        if not executed(events).success:
            break
    return [] if branch is not None else events


def executed(events: list[StowEvent]) -> StowEvent:
    """The last stow the chain continued from (branch 0 of a branched state)."""
    return next(e for e in reversed(events) if e.branch is None or e.branch.executed)


def _counterfactuals(pre: tuple, world, cell, k: int, rng: np.random.Generator
                     ) -> list[StowIntent]:
    """Up to ``k`` distinct candidates of the planner for this state, drawn without
    replacement: proposed from the rendered pre-stow masks and the induct image as
    planner_node does (``geometry.candidates.propose_candidates`` on the 64 x 64 grid; in a
    gap just wide enough its left- and right-aligned boxes coincide)."""
    pre_rgb, pre_labels, _, induct, _, _ = pre
    try:
        item = item_mask_from_induct(induct, induct_px_per_m=cell.induct_px_per_m,
                                     bin_width_m=world.bin.width_m,
                                     bin_height_m=world.bin.height_m, resolution=BRANCH_GRID)
        slots, _ = prepare_pre_state(pre_rgb, pre_labels, BRANCH_GRID)
        proposed = propose_candidates(slots, item)
    except InvalidInputError:   # no item seen at the induct station: no alternatives
        return []
    candidates = list({tuple(c.as_vector()): c for c in proposed}.values())
    pick = rng.choice(len(candidates), size=min(k, len(candidates)), replace=False)
    return [candidates[int(i)] for i in sorted(pick)]


def _branched(eng: Engine, world, spec, intent: StowIntent, pre: tuple,
              rng: np.random.Generator, textures: dict, config: SimConfig, cell,
              stow_id: str, bin_id: str, stamp: int, key: tuple[int, int, int]
              ) -> list[StowEvent]:
    """The stow that happened (branch 0, the main stream's noise: the chain goes on from it)
    and up to ``config.branches - 1`` counterfactual branches from the same saved state,
    each executed and rendered with noise of its own, each repeated once with independent
    noise (the oracle's value). Branch b's stamp is the stow's + b ms (bags buffer events by
    stamp); its stow id is ``{stow_id}-b{b}``."""
    seed, bin_index, step = (int(v) for v in key)

    def seeded(purpose: int, b: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([seed, bin_index, step, purpose,
                                                             b]))

    before = world.snapshot()
    intents = [intent] + _counterfactuals(pre, world, cell, config.branches - 1,
                                          seeded(PICK, 0))
    events: list[StowEvent] = [None] * len(intents)   # type: ignore[list-item]
    repeats = []
    # The counterfactuals first: an engine's restore removes items added since a snapshot
    # but cannot bring back a later one, so the bin's own stow (branch 0) runs last and
    # the chain goes on from it.
    for b in [*range(1, len(intents)), 0]:
        world.restore(before)
        outcome, _ = world.execute(intents[b], spec, seeded(REPEAT, b))
        repeats.append((b, bool(outcome.success), float(np.float32(outcome.lo_after_m))))
        world.restore(before)
        events[b] = _stow(eng, world, spec, intents[b], pre, seeded(BRANCH, b) if b else rng,
                          textures, config, cell, f'{stow_id}-b{b}' if b else stow_id, bin_id,
                          stamp + b * 1_000_000, step)
    for b, ok, lo_after in repeats:
        events[b].branch = StowBranch(stow_id, b, len(events), ok, lo_after)
    return events


def _stow(eng: Engine, world, spec, intent, pre: tuple, rng: np.random.Generator,
          textures: dict, config: SimConfig, cell, stow_id: str, bin_id: str,
          stamp: int, step: int) -> StowEvent:
    """Execute one stow in ``world`` and render its post-stow state into a StowEvent."""
    pre_rgb, pre_labels, pre_of, induct, side, dims = pre
    bin_spec = world.bin
    outcome, item = world.execute(intent, spec, rng)
    post_rgb, post_labels, post_of = eng.render_bin(world, config.height_px, rng, textures,
                                                    cell)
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
                'kind': spec.kind, 'chain_step': step, 'family': config.family,
                'engine': config.engine},
        induct_side_rgb=side, dimensions=dims)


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
    pool = OrderedPool(workers)
    bar = tqdm(total=n_events, unit='event', desc='forest sim', disable=not progress)
    try:
        while count < n_events:
            batch = range(next_bin, next_bin + max(4 * workers, 8))
            next_bin = batch.stop
            chains = pool.imap(fn, batch)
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
                if count >= n_events:
                    break  # the rest of the batch is not needed (nor simulated)
    finally:
        bar.close()
        pool.close()  # waits for the bins still running, cancels the rest


def write_events(out: str | os.PathLike, n_events: int, seed: int, config: SimConfig, *,
                 workers: int = 1, progress: bool = True,
                 armbench_dir: str | os.PathLike | None = None) -> list[StowEvent]:
    """Generate n_events events into the bag ``out`` (and the ARMBench-style directory);
    returns them without their images (their flags, outcomes and ids, for a summary)."""
    summary = []
    with BagWriter(out) as writer:
        for ev in generate_events(n_events, seed, config=config, workers=workers,
                                  progress=progress):
            writer.write_event(ev)
            if armbench_dir is not None:
                write_stow_dir(ev, armbench_dir)
            ev.pre_rgb = ev.post_rgb = ev.induct_rgb = ev.induct_side_rgb = None  # the flags
            ev.pre_labels = ev.post_labels = None
            summary.append(ev)
    return summary


def phenomenon_rates(events: list[StowEvent]) -> dict[str, float]:
    """Fraction of events showing each phenomenon (multi_shift: of sweep events)."""
    out = {}
    sweeps = [e for e in events if int(e.intent.mode) == 1]
    for name in PHENOMENA:
        pool = sweeps if name == 'multi_shift' else events
        out[name] = float(np.mean([e.extras['phenomena'][name] for e in pool])) if pool else 0.0
    out['sweep_fraction'] = len(sweeps) / max(len(events), 1)
    return out
