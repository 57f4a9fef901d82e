# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Closed-loop planning in the simulator: bins filled stow by stow under a planning policy.

Protocol, per bin ``b`` of seed ``S`` (every policy sees the same of each):

- the bin and its pre-existing items are those of bin ``b`` of ``forest sim --seed S``
  (the generator's fill, from ``SeedSequence([S, b])``, 5 % to ``fill_max`` = 65 % of the
  width); a smaller ``fill_max`` draws the same bin emptier (the emptier-bin protocol);
- the items to stow come from their own stream ``SeedSequence([S, b, ITEMS])``; an item
  taller or wider than the bin opening (less 1 cm) is skipped, the same for every policy;
- at stow ``t`` the pre-stow image, label map and induct image are rendered, the planner's
  candidates are proposed from them (``forest_model.planning.plan_inputs`` on the
  64 x 64 grid, as planner_node does), the policy picks one, and the simulator executes it
  from the saved state with the execution noise of ``SeedSequence([S, b, t, NOISE])``;
- the bin ends when the item cannot fit even after a sweep (the bin's total free floor width
  is less than the item's width + 1 cm), when it holds the world model's item capacity,
  after a failed stow (item not in the bin, or an item pushed out: the bin needs a person),
  or at the stow budget.

A stow's *realized DLO* is the simulator's LO after minus LO before; its *score* is the
realized DLO, or minus the LO before when the stow failed (a failed stow ends the bin and
so loses all its space). The oracle executes every candidate from the saved state with
``oracle_seeds`` noise seeds of its own (never the evaluation's) and picks the best mean
score. With ``score_all`` every other policy's stows are judged the same way (the oracle's
values of all candidates at that state, recorded, not used for the choice): the regret of
each decision.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
import hashlib
import json
import time

import numpy as np
import torch
from tqdm import tqdm

from forest_model.dlo import DloPredictor
from forest_model.errors import ConfigError, ForestError, InvalidInputError
from forest_model.geometry import copy_paste_gravity, lo_from_masks, lo_from_state
from forest_model.online.engine import ForesightEngine, StowQuery
from forest_model.parallel import OrderedPool
from forest_model.planning import (
    PLAN_GRID,
    PLANNER,
    PLANNER_OBJECTIVE,
    Objective,
    choose,
    plan_inputs,
)
from forest_model.sim.family import BASE, CellSetting, draw_cell, family
from forest_model.sim.pymunk.catalogue import ItemSpec, sample_bin, sample_item
from forest_model.sim.pymunk.engine import cell_physics, fill_bin, world_pieces
from forest_model.sim.pymunk.render import render_bin, render_induct
from forest_model.sim.pymunk.world import CM, PhysicsConfig, StowOutcome, StowWorld
from forest_model.types import StowIntent, StowMode

__all__ = ['ClosedLoopConfig', 'Decision', 'POLICIES', 'PLANNER_SAMPLES', 'PLANNER_STEPS',
           'Policy', 'StowRecord', 'StowState', 'VALIDATION_SEED', 'build_policies', 'cpg_dlo',
           'cpg_posts', 'execute_from', 'init_policy_worker', 'oracle_scores', 'run_bin',
           'run_closed_loop', 'score_of', 'stow_score', 'worker_policies']

#: Policy names in report order. forest: FOREST at the planner's sampling, chosen by
#: ``planning.choose`` under the run's objective (by default planner_node's: the geometric
#: DLO of the predicted masks; ``--objective learned``: the DLO predictor's);
#: forest_geometric: the same objective, always on the geometric DLO; forest_node: the
#: objective at the foresight node's (the checkpoint's) sampling.
POLICIES = ('random', 'heuristic', 'cp_gravity', 'dlo_cpg', 'forest', 'forest_geometric',
            'forest_node', 'oracle')
#: planner_node's defaults (forest_ros/params.py, table 'planner'): 2 steps x 4 samples.
PLANNER_STEPS, PLANNER_SAMPLES = PLANNER.steps, PLANNER.samples
#: The grid the candidates and the CP+G masks are laid out on (planner_node's).
GRID = PLAN_GRID
#: Purposes of the seed sequences [seed, bin, (stow,) purpose, ...].
NOISE, RENDER, INDUCT, ORACLE, RANDOM, ITEMS = range(6)
_MARGIN_CM = 1.0


#: The simulator seed on which closed-loop choices are made (bags/README.md: validation).
VALIDATION_SEED = 6000


@dataclass(frozen=True)
class ClosedLoopConfig:
    """What is evaluated: bins first_bin..first_bin+bins-1 of ``seed``."""

    seed: int = VALIDATION_SEED
    bins: int = 30
    first_bin: int = 0
    budget: int = 8              # stows per bin at most
    oracle_seeds: int = 3
    positions: int = PLANNER.positions   # direct-insert candidates (planner_node's default)
    sweeps: int = PLANNER.sweeps         # sweep candidates
    height_px: int = 64          # rendered image height (the cpu recipe's data)
    max_items: int = 15          # items a bin may hold (the world model's capacity)
    score_all: bool = True       # record the oracle's values of every policy's candidates
    #: pre-fill drawn in [0.05, fill_max] of the bin width; None: the world's own (base 0.65)
    fill_max: float | None = None
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    #: the simulator's world family each bin's cell is drawn from (sim/family.py)
    family: str = 'base'

    def validate(self) -> None:
        """Raise InvalidInputError naming the first field out of range."""
        for name, low in (('bins', 1), ('budget', 1), ('oracle_seeds', 1), ('positions', 0),
                          ('sweeps', 1), ('height_px', 16), ('max_items', 1),
                          ('first_bin', 0)):
            value = getattr(self, name)
            if int(value) < low:
                raise InvalidInputError(f'{name}: expected >= {low}, got {value}')
        if self.fill_max is not None and not 0.05 <= self.fill_max <= 1.0:
            raise InvalidInputError(f'fill_max: expected in [0.05, 1], got {self.fill_max}')
        try:
            family(self.family)
        except ConfigError as exc:
            raise InvalidInputError(str(exc)) from exc

    def cell(self, bin_index: int) -> CellSetting:
        """The cell of one bin (its family's draw, with fill_max when set)."""
        cell = draw_cell(self.family, self.seed, bin_index)
        return cell if self.fill_max is None else replace(cell, fill_max=self.fill_max)


def seeded(*entropy: int) -> np.random.Generator:
    """The closed loop's generators: one per purpose, from SeedSequence(entropy)."""
    return np.random.default_rng(np.random.SeedSequence([int(e) for e in entropy]))


@dataclass
class StowState:
    """What a policy sees before one stow (and, for the oracle, the simulator state)."""

    bin_index: int
    step: int
    snapshot: dict
    spec: ItemSpec
    query: StowQuery            # image space, as the foresight node receives it
    pre_slots: np.ndarray       # (S, GRID, GRID) bool, slot 0 empty
    pre_rgb: np.ndarray         # (GRID, GRID, 3) uint8
    item: np.ndarray            # (GRID, GRID) bool canonical item
    candidates: list[StowIntent]
    seed: int
    physics: PhysicsConfig
    oracle_seeds: int

    def oracle_rngs(self) -> list[np.random.Generator]:
        """The oracle's own noise seeds (purpose ORACLE, never the evaluation's NOISE)."""
        return [seeded(self.seed, self.bin_index, self.step, ORACLE, j)
                for j in range(self.oracle_seeds)]


@dataclass(frozen=True)
class Decision:
    """A policy's pick and the per-candidate values it ranked by (higher = better)."""

    index: int
    values: tuple[float, ...] = ()


#: A policy: the state before a stow -> its pick among state.candidates.
Policy = Callable[[StowState], Decision]


@dataclass
class StowRecord:
    """One executed stow (snapshot kept in memory only; ``to_dict`` drops it)."""

    policy: str
    bin_index: int
    step: int
    pre_hash: str
    item: dict                  # ItemSpec.to_dict()
    item_hash: str
    noise_entropy: list[int]
    intents: list[list[float]]  # every candidate as StowIntent.as_vector() lays it out
    candidates: int
    direct_candidates: int
    choice: int
    mode: str
    values: list[float]
    oracle_values: list[float]  # the oracle's mean score of every candidate (score_all)
    success: bool
    reason: str
    dlo_m: float
    score_m: float
    lo_before_m: float
    lo_after_m: float
    moved: int
    items_before: int
    decision_ms: float
    snapshot: dict | None = None

    def to_dict(self) -> dict:
        """JSON-ready record without the snapshot."""
        d = dict(self.__dict__)
        d.pop('snapshot')
        return d


def _hash(obj: object) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _intent_values(intent: StowIntent) -> list[float]:
    sweep = intent.sweep_box if intent.sweep_box is not None else (0.0, 0.0, 0.0, 0.0)
    return [float(intent.mode), *map(float, intent.placement_box), *map(float, sweep)]


def stow_score(outcome: StowOutcome) -> float:
    """Realized DLO (m), or minus the LO before when the stow failed."""
    return score_of(outcome.success, outcome.lo_before_m, outcome.lo_after_m)


def score_of(success: bool, lo_before_m: float, lo_after_m: float) -> float:
    """A stow's score from its outcome's fields (stow_score)."""
    if not success:
        return -float(lo_before_m)
    return float(lo_after_m - lo_before_m)


def execute_from(world: StowWorld, snapshot: dict, intent: StowIntent, spec: ItemSpec,
                 rng: np.random.Generator) -> StowOutcome:
    """Restore ``world`` to ``snapshot`` and run one stow in it."""
    world.restore(snapshot)
    outcome, _ = world.execute(intent, spec, rng)
    return outcome


def oracle_scores(state: StowState) -> np.ndarray:
    """(K,) mean score of every candidate over the oracle's own noise seeds."""
    world = StowWorld.from_snapshot(state.snapshot, config=state.physics)
    rngs_per = [state.oracle_rngs() for _ in state.candidates]
    return np.array([np.mean([stow_score(execute_from(world, state.snapshot, intent,
                                                      state.spec, rng)) for rng in rngs])
                     for intent, rngs in zip(state.candidates, rngs_per)])


def cpg_dlo(state: StowState) -> tuple[list[np.ndarray], np.ndarray]:
    """Copy-paste + gravity post masks of every candidate and their geometric DLO (m)."""
    return cpg_posts(state.pre_slots, state.item, state.candidates, state.query.bin_width_m)


def cpg_posts(pre_slots: np.ndarray, item: np.ndarray, candidates: Sequence[StowIntent],
              bin_width_m: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Copy-paste + gravity post masks of the candidates and their geometric DLO (m)."""
    lo_pre = lo_from_masks(pre_slots, bin_width_m)
    posts = [copy_paste_gravity(pre_slots, item, c.as_vector()) for c in candidates]
    return posts, np.array([lo_from_masks(p, bin_width_m) - lo_pre for p in posts])


def _argmax(values: Sequence[float]) -> Decision:
    v = np.asarray(values, dtype=np.float64)
    return Decision(int(np.argmax(np.where(np.isfinite(v), v, -np.inf))),
                    tuple(float(x) for x in v))


def random_policy(state: StowState) -> Decision:
    """A candidate drawn uniformly, seeded by (seed, bin, stow)."""
    rng = seeded(state.seed, state.bin_index, state.step, RANDOM)
    return Decision(int(rng.integers(len(state.candidates))))


def heuristic_policy(state: StowState) -> Decision:
    """The leftmost direct insert (candidates are proposed only where the item fits), else
    the first sweep."""
    direct = [(c.placement_box[0], k) for k, c in enumerate(state.candidates)
              if c.mode == StowMode.DIRECT_INSERT]
    if direct:
        return Decision(min(direct)[1])
    return Decision(next(k for k, c in enumerate(state.candidates)
                         if c.mode == StowMode.SWEEP_INSERT))


def cpg_policy(state: StowState) -> Decision:
    """Best geometric DLO of the copy-paste + gravity post masks."""
    return _argmax(cpg_dlo(state)[1])


def dlo_cpg_policy(dlo: DloPredictor, state: StowState) -> Decision:
    """Best DLO of the learned predictor applied to copy-paste + gravity post masks."""
    posts, _ = cpg_dlo(state)
    k = len(posts)
    values = dlo.predict_batch([state.pre_rgb] * k, [state.pre_slots] * k, posts,
                               state.query.bin_width_m)
    return _argmax(values)


def forest_policy(engine: ForesightEngine, steps: int, samples: int, objective: Objective,
                  state: StowState) -> Decision:
    """planner_node's rule (``planning.choose`` under ``objective``) on FOREST's predictions:
    all K candidates in one batched call. The decision's values are the DLO it ranks by."""
    preds = engine.predict(state.query, state.candidates, steps=steps, samples=samples, seed=0)
    learned = [p.dlo_m for p in preds]
    geometric = [p.dlo_geometric_m for p in preds]
    choice = choose(state.candidates, learned, [p.confidence for p in preds],
                    dlo_geometric_m=geometric, objective=objective)
    ranked = geometric if objective.dlo == 'geometric' else learned
    return Decision(choice.index, tuple(float(v) for v in ranked))


def oracle_policy(state: StowState) -> Decision:
    """Best mean score over the oracle's own execution-noise seeds."""
    return _argmax(oracle_scores(state))


def build_policies(names: Sequence[str], *, engine: ForesightEngine | None = None,
                   dlo: DloPredictor | None = None, steps: int = PLANNER_STEPS,
                   samples: int = PLANNER_SAMPLES, node_steps: int | None = None,
                   node_samples: int | None = None, objective: Objective = PLANNER_OBJECTIVE
                   ) -> dict[str, Policy]:
    """The named policies (POLICIES); forest* need ``engine``, dlo_cpg needs ``dlo``.

    :param node_steps: forest_node's steps (default: the checkpoint's sampling config).
    :param objective: the choice rule of forest and forest_node (planner_node's by default);
        forest_geometric uses it with the geometric DLO.
    """
    out: dict[str, Policy] = {}
    for name in names:
        if name not in POLICIES:
            raise InvalidInputError(f'policy {name!r}: expected one of {", ".join(POLICIES)}')
        if name.startswith('forest') and engine is None:
            raise InvalidInputError(f'policy {name}: needs a world model')
        if name == 'dlo_cpg' and dlo is None:
            raise InvalidInputError('policy dlo_cpg: needs a DLO predictor')
    simple: dict[str, Policy] = {'random': random_policy, 'heuristic': heuristic_policy,
                                 'cp_gravity': cpg_policy, 'oracle': oracle_policy}
    for name in names:
        if name in simple:
            out[name] = simple[name]
        elif name == 'dlo_cpg':
            out[name] = partial(dlo_cpg_policy, dlo)
        elif name == 'forest':
            out[name] = partial(forest_policy, engine, steps, samples, objective)
        elif name == 'forest_geometric':
            out[name] = partial(forest_policy, engine, steps, samples,
                                replace(objective, dlo='geometric'))
        else:   # forest_node
            node = engine.model.sampling   # type: ignore[union-attr]
            out[name] = partial(forest_policy, engine, node_steps or node.steps,
                                node_samples or node.samples, objective)
    return out


def _next_item(items: np.random.Generator, world: StowWorld, cell: CellSetting
               ) -> ItemSpec | None:
    for _ in range(50):
        spec = sample_item(items, cell)
        if (spec.height_m * CM <= world.H - _MARGIN_CM
                and spec.width_m * CM <= world.W - _MARGIN_CM):
            return spec
    return None


def _observe(world: StowWorld, spec: ItemSpec, cfg: ClosedLoopConfig, bin_index: int,
             step: int, textures: dict, cell: CellSetting = BASE) -> StowState:
    pre_rgb, labels, _ = render_bin(world.bin, world_pieces(world), cfg.height_px,
                                    seeded(cfg.seed, bin_index, step, RENDER), textures=textures,
                                    cell=cell)
    induct = render_induct(spec, seeded(cfg.seed, bin_index, step, INDUCT), cell)
    query = StowQuery(f'stow-{cfg.seed}-{bin_index:06d}-{step}', pre_rgb, labels, induct,
                      spec.props, world.bin.width_m, world.bin.height_m)
    got = plan_inputs(pre_rgb, labels, induct, induct_px_per_m=cell.induct_px_per_m,
                      bin_width_m=world.bin.width_m, bin_height_m=world.bin.height_m,
                      positions=cfg.positions, sweeps=cfg.sweeps, resolution=GRID)
    return StowState(bin_index, step, world.snapshot(), spec, query, got.pre_slots, got.pre_rgb,
                     got.item, got.candidates, cfg.seed, world.config, cfg.oracle_seeds)


def run_bin(cfg: ClosedLoopConfig, bin_index: int, name: str, policy: Policy
            ) -> tuple[list[StowRecord], dict]:
    """Fill one bin under one policy.

    :returns: the stow records and the bin summary (items stowed, end reason, LO left).
    """
    rng = seeded(cfg.seed, bin_index)      # the generator's bin and fill (simulate_bin)
    cell = cfg.cell(bin_index)
    world = StowWorld(sample_bin(rng, cell), config=cell_physics(cell, cfg.physics))
    fill_bin(world, rng, cell)
    items = seeded(cfg.seed, bin_index, ITEMS)
    textures: dict = {}
    records: list[StowRecord] = []
    end = 'budget'
    start_items = len(world.items)
    for step in range(cfg.budget):
        spec = _next_item(items, world, cell)
        if spec is None:
            end = 'no item fits the opening'
            break
        free_cm = sum(b - a for a, b in world.free_gaps())
        if free_cm < spec.width_m * CM + _MARGIN_CM:
            end = 'full'
            break
        if len(world.items) >= cfg.max_items:
            end = 'capacity'
            break
        try:
            state = _observe(world, spec, cfg, bin_index, step, textures, cell)
        except ForestError as exc:
            end = f'observation failed: {exc}'
            break
        t0 = time.perf_counter()
        decision = policy(state)
        decision_ms = (time.perf_counter() - t0) * 1e3
        if name == 'oracle':
            judged = list(decision.values)
        else:
            judged = [float(v) for v in oracle_scores(state)] if cfg.score_all else []
        intent = state.candidates[decision.index]
        noise = [cfg.seed, bin_index, step, NOISE]
        outcome = execute_from(world, state.snapshot, intent, spec, seeded(*noise))
        records.append(StowRecord(
            policy=name, bin_index=bin_index, step=step, pre_hash=_hash(state.snapshot),
            item=spec.to_dict(), item_hash=_hash(spec.to_dict()), noise_entropy=noise,
            intents=[_intent_values(c) for c in state.candidates],
            candidates=len(state.candidates),
            direct_candidates=sum(c.mode == StowMode.DIRECT_INSERT for c in state.candidates),
            choice=decision.index,
            mode='sweep' if intent.mode == StowMode.SWEEP_INSERT else 'direct',
            values=list(decision.values), oracle_values=judged,
            success=bool(outcome.success), reason=outcome.reason,
            dlo_m=float(outcome.lo_after_m - outcome.lo_before_m),
            score_m=stow_score(outcome), lo_before_m=float(outcome.lo_before_m),
            lo_after_m=float(outcome.lo_after_m), moved=int(outcome.moved),
            items_before=len(state.snapshot['items']), decision_ms=decision_ms,
            snapshot=state.snapshot))
        if not outcome.success:
            end = 'failed stow'
            break
    lo_end = records[-1].lo_after_m if records else lo_from_state(world)
    summary = {'policy': name, 'bin_index': bin_index, 'bin_width_m': world.bin.width_m,
               'start_items': start_items, 'stows': len(records),
               'items': sum(r.success for r in records),
               'failed': sum(not r.success for r in records), 'end': end, 'lo_end_m': lo_end}
    return records, summary


#: The policies of a worker process (built once by its initializer).
_WORKER: dict[str, Mapping[str, Callable]] = {}


def init_policy_worker(make_policies: Callable[[], Mapping[str, Callable]]) -> None:
    """A worker process's initializer: one torch thread, the policies built once."""
    torch.set_num_threads(1)
    _WORKER['policies'] = make_policies()


def worker_policies() -> Mapping[str, Callable]:
    """The policies init_policy_worker built in this worker process."""
    return _WORKER['policies']


def _bin_job(bin_index: int, *, cfg: ClosedLoopConfig,
             policies: Mapping[str, Policy] | None = None
             ) -> list[tuple[list[StowRecord], dict]]:
    chosen = worker_policies() if policies is None else policies
    return [run_bin(cfg, bin_index, name, policy) for name, policy in chosen.items()]


def run_closed_loop(cfg: ClosedLoopConfig, make_policies: Callable[[], Mapping[str, Policy]],
                    *, workers: int = 1, progress: bool = True, keep_snapshots: bool = False
                    ) -> tuple[list[StowRecord], list[dict]]:
    """Run every policy of ``make_policies()`` on every bin of ``cfg``.

    :param make_policies: builds the policies (called once per worker process; with
        workers > 1 it must be picklable, e.g. a functools.partial of build_policies).
    :returns: all stow records and all bin summaries, in (bin, policy) order.
    """
    cfg.validate()
    if workers < 1:
        raise InvalidInputError(f'workers: expected >= 1, got {workers}')
    bins = range(cfg.first_bin, cfg.first_bin + cfg.bins)
    records: list[StowRecord] = []
    summaries: list[dict] = []
    with OrderedPool(workers, initializer=init_policy_worker, initargs=(make_policies,)) as pool:
        job = partial(_bin_job, cfg=cfg, policies=None if pool.parallel else make_policies())
        results = pool.imap(job, bins)
        for per_policy in tqdm(results, total=len(bins), unit='bin', desc='forest plan-eval',
                               disable=not progress):
            for recs, summary in per_policy:
                for r in recs:
                    if not keep_snapshots:
                        r.snapshot = None
                records += recs
                summaries.append(summary)
    return records, summaries
