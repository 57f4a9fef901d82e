# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The pod protocol: a stream of items stowed into a pod of bins, the policy choosing the bin
and the intent of every stow (`forest plan-eval --pod`), on either physics engine.

Protocol, per pod ``p`` of seed ``S`` (every policy sees the same of each):

- the pod's cell is drawn from the engine's world family with ``draw_cell(family, S,
  POD_TAG * 100_000 + p)``, so pods never coincide with the bins of ``forest sim`` or of
  the single-bin closed loop; its ``bins`` bins are drawn from ``SeedSequence([S, POD_TAG, p,
  b])`` (mixed widths), each pre-filled by the engine to a fraction drawn in [0.05,
  ``fill_max``] of its width (mixed fills);
- the items come from one stream ``SeedSequence([S, POD_TAG, p, ITEMS])`` of the engine's
  catalogue;
- before each stow ``t`` every bin that can take the item is observed (pre-stow image and
  label map rendered with ``SeedSequence([S, POD_TAG, p, b, version, RENDER])``, where a bin's
  version counts the stows it has taken; the induct image once per stow), and the planner's
  candidates are proposed in it from what the cameras see (``planning.plan_inputs``
  on the 64 x 64 grid, as planner_node does);
- a bin can take the item when the item fits its opening (height, width and, in 3D, depth,
  less 1 cm), its free floor width is at least the item's width + 1 cm (a sweep can make
  room), it holds fewer than ``max_items`` items and it is open;
- the policy picks one (bin, candidate); the engine executes it in that bin with the noise of
  ``SeedSequence([S, POD_TAG, p, t, NOISE])``. A failed stow (item outside the bin, sticking
  out, an item pushed out) closes that bin: it needs a person, and takes no more items;
- the pod ends when no bin can take the next item, or after ``budget`` stows.

A stow's *score* is as in the single-bin loop (closed_loop.stow_score): the realized DLO in
the chosen bin, or minus that bin's LO before when the stow failed (the bin's space is lost).
The oracle executes every candidate of every bin from its saved state with ``oracle_seeds``
noise seeds of its own and picks the best mean score; its cost is stated in the report.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
import time
from typing import Any

import numpy as np
from tqdm import tqdm

from forest_model.dlo import DloPredictor
from forest_model.errors import ConfigError, ForestError, InvalidInputError
from forest_model.evaluation.closed_loop import (
    cpg_posts,
    init_policy_worker,
    seeded,
    stow_score,
    worker_policies,
)
from forest_model.geometry import (
    capacity_from_state,
    lo_from_state,
)
from forest_model.online.engine import ForesightEngine, StowQuery
from forest_model.online.pod_inputs import PodValueInputs, pod_features, pod_values
from forest_model.online.pod_value import PodValueHead
from forest_model.parallel import OrderedPool
from forest_model.planning import (
    PLAN_GRID,
    PLANNER,
    PLANNER_OBJECTIVE,
    Objective,
    choose_pod,
    free_gaps,
    plan_inputs,
)
from forest_model.settings import setting
from forest_model.sim.engines import engine as engine_named
from forest_model.sim.engines import families_of
from forest_model.sim.family import draw_cell, family
from forest_model.sim.protocol import CM, Engine
from forest_model.types import StowIntent, StowMode

__all__ = ['POD_POLICIES', 'POD_SEEDS', 'BinView', 'PodConfig', 'PodDecision', 'PodState',
           'build_pod_policies', 'compact_stow', 'ranking_dataset', 'run_pod', 'run_pods']

#: Policy names in report order.
POD_POLICIES = ('random', 'heuristic_emptiest', 'heuristic_first_fit', 'heuristic_best_fit',
                'cp_gravity', 'dlo_cpg', 'forest', 'oracle', 'oracle_lo')
#: The heuristics a stow engineer would write (the reference of the paired differences).
HEURISTICS = ('heuristic_emptiest', 'heuristic_first_fit', 'heuristic_best_fit')
#: Seeds by engine and role (bags/README.md): validation decides, test reports once.
POD_SEEDS = {'pymunk': {'validation': 6000, 'test': 2000},
             'bullet': {'validation': 7200, 'test': 7100}}
#: The pod protocol's tag in every seed sequence (pods differ from forest sim's bins).
POD_TAG = 31
GRID = PLAN_GRID
NOISE, RENDER, INDUCT, ORACLE, RANDOM, ITEMS, CATALOGUE = range(7)
#: Items drawn from a pod's catalogue for its width distribution (capacity LO).
CATALOGUE_DRAWS = 2000
_MARGIN_CM = 1.0


@dataclass(frozen=True)
class PodConfig:
    """What is evaluated: pods first_pod..first_pod+pods-1 of ``seed`` on ``engine``."""

    seed: int = POD_SEEDS['pymunk']['validation']
    pods: int = setting(20, 'pods to fill, every policy on the same ones', low=1,
                        metavar='N')
    first_pod: int = setting(0, 'index of the first pod', low=0, metavar='N')
    bins: int = setting(8, 'bins per pod (chosen on validation: docs/experiments/'
                        '2026-12-23-pod-decision.md)', low=1, high=32, metavar='B')
    budget: int = setting(60, 'stows per pod at most', low=1, metavar='N')
    oracle_seeds: int = setting(2, "noise seeds the pod oracle executes each candidate with "
                                "(its own, never the evaluation's)", low=1, metavar='N')
    positions: int = PLANNER.positions
    sweeps: int = PLANNER.sweeps
    height_px: int = 64
    max_items: int = 15          # items a bin may hold (the world model's capacity)
    fill_max: float | None = None   # pre-fill drawn in [0.05, fill_max]; None: the world's
    engine: str = setting('pymunk', 'physics engine of the pods', choices=('pymunk', 'bullet'))
    family: str = 'base'
    #: judge every policy's decisions by the oracle's values of all candidates at that state
    #: (recorded, never used for the choice): regret, rank correlation, top-1 agreement
    judge: bool = setting(False, "record the oracle's value of every candidate at every "
                          "policy's decision (the ranking diagnosis; costs an oracle call per "
                          'stow)')

    def validate(self) -> None:
        """Raise InvalidInputError naming the first field out of range."""
        for name, low in (('pods', 1), ('bins', 1), ('budget', 1), ('oracle_seeds', 1),
                          ('positions', 0), ('sweeps', 1), ('height_px', 16),
                          ('max_items', 1), ('first_pod', 0)):
            value = getattr(self, name)
            if int(value) < low:
                raise InvalidInputError(f'{name}: expected >= {low}, got {value}')
        if self.bins > 32:
            raise InvalidInputError(f'bins: expected <= 32, got {self.bins}')
        if self.fill_max is not None and not 0.05 <= self.fill_max <= 1.0:
            raise InvalidInputError(f'fill_max: expected in [0.05, 1], got {self.fill_max}')
        try:
            family(self.family, families_of(self.engine))
        except ConfigError as exc:
            raise InvalidInputError(str(exc)) from exc

    def cell(self, pod: int) -> Any:
        """The pod's cell (its family's draw, with fill_max when set)."""
        cell = draw_cell(self.family, self.seed, POD_TAG * 100_000 + pod,
                         families_of(self.engine))
        return cell if self.fill_max is None else replace(cell, fill_max=self.fill_max)

    @property
    def induct_px_per_m(self) -> float:
        return family(self.family, families_of(self.engine)).induct_px_per_m


@dataclass
class BinView:
    """One bin as the planner sees it before a stow (and its saved simulator state)."""

    bin: int                    # index in the pod
    query: StowQuery            # image space, as the foresight node receives it
    pre_slots: np.ndarray       # (S, GRID, GRID) bool, slot 0 empty
    pre_rgb: np.ndarray         # (GRID, GRID, 3) uint8
    item: np.ndarray            # (GRID, GRID) bool canonical item in this bin's scale
    candidates: list[StowIntent]
    snapshot: Any


@dataclass
class PodState:
    """What a policy sees before one stow: every bin that can take the item."""

    pod: int
    step: int
    views: list[BinView]
    spec: Any
    seed: int
    oracle_seeds: int
    worlds: list[Any] = field(repr=False, default_factory=list)   # the oracle's
    #: the smallest and largest item width of the pod's catalogue (its planner knows them)
    item_widths: tuple[float, float] = (0.015, 0.3)

    def oracle_rngs(self, b: int, k: int) -> list[np.random.Generator]:
        return [seeded(self.seed, POD_TAG, self.pod, self.step, ORACLE, b, k, j)
                for j in range(self.oracle_seeds)]


@dataclass(frozen=True)
class PodDecision:
    """A policy's pick: the index into state.views and into that view's candidates, and the
    per-candidate values it ranked by (bin by bin, higher = better)."""

    view: int
    index: int
    values: tuple[tuple[float, ...], ...] = ()
    #: per view, the (K, F) candidate features it ranked from (the forest policy's)
    features: tuple[np.ndarray, ...] | None = None


PodPolicy = Callable[[PodState], PodDecision]


def _flat_argmax(values: Sequence[Sequence[float]]) -> PodDecision:
    best, where = -np.inf, (0, 0)
    for v, per in enumerate(values):
        for k, x in enumerate(per):
            if np.isfinite(x) and x > best:
                best, where = float(x), (v, k)
    return PodDecision(*where, tuple(tuple(float(x) for x in per) for per in values))


def _leftmost(view: BinView) -> int:
    direct = [(c.placement_box[0], k) for k, c in enumerate(view.candidates)
              if c.mode == StowMode.DIRECT_INSERT]
    if direct:
        return min(direct)[1]
    return next(k for k, c in enumerate(view.candidates) if c.mode == StowMode.SWEEP_INSERT)


def _free_width(view: BinView) -> float:
    """The free floor width the bin camera shows, as a fraction of the opening."""
    return float(sum(b - a for a, b in free_gaps(view.pre_slots.any(axis=(0, 1)))))


def random_policy(state: PodState) -> PodDecision:
    """A (bin, candidate) drawn uniformly among all candidates of the pod."""
    rng = seeded(state.seed, POD_TAG, state.pod, state.step, RANDOM)
    flat = [(v, k) for v, view in enumerate(state.views) for k in range(len(view.candidates))]
    return PodDecision(*flat[int(rng.integers(len(flat)))])


def emptiest_policy(state: PodState) -> PodDecision:
    """The bin with the most free floor width (in meters), its leftmost direct insert."""
    v = int(np.argmax([_free_width(view) * view.query.bin_width_m for view in state.views]))
    return PodDecision(v, _leftmost(state.views[v]))


def first_fit_policy(state: PodState) -> PodDecision:
    """The first bin of the pod with a direct insert, its leftmost one; else the emptiest."""
    for v, view in enumerate(state.views):
        if any(c.mode == StowMode.DIRECT_INSERT for c in view.candidates):
            return PodDecision(v, _leftmost(view))
    return emptiest_policy(state)


def best_fit_policy(state: PodState) -> PodDecision:
    """Best fit: the direct insert whose free gap (in meters) is the tightest of the pod;
    with no direct insert anywhere, the emptiest bin's sweep."""
    best, where = np.inf, None
    for v, view in enumerate(state.views):
        gaps = free_gaps(view.pre_slots.any(axis=(0, 1)))
        for k, c in enumerate(view.candidates):
            if c.mode != StowMode.DIRECT_INSERT:
                continue
            mid = 0.5 * (c.placement_box[0] + c.placement_box[2])
            width = next((b - a for a, b in gaps if a - 1e-6 <= mid <= b + 1e-6), np.inf)
            key = width * view.query.bin_width_m + 1e-6 * c.placement_box[0]
            if key < best:
                best, where = key, (v, k)
    return PodDecision(*where) if where is not None else emptiest_policy(state)


def _cpg(view: BinView) -> tuple[list[np.ndarray], np.ndarray]:
    return cpg_posts(view.pre_slots, view.item, view.candidates, view.query.bin_width_m)


def cpg_policy(objective: Objective, state: PodState) -> PodDecision:
    """Best value of the copy-paste + gravity post masks over the pod, under the objective's
    DLO: its change of capacity LO (objective.dlo 'capacity'), else the geometric LO change."""
    if objective.dlo != 'capacity':
        return _flat_argmax([_cpg(view)[1] for view in state.views])
    values = []
    for view in state.views:
        posts, _ = _cpg(view)
        labels = [_labels(p) for p in posts]
        values.append(objective.capacity_dlo(_labels(view.pre_slots), labels,
                                             view.query.bin_width_m))
    return _flat_argmax(values)


def _labels(slots: np.ndarray) -> np.ndarray:
    """(S, R, R) bool slots -> (R, R) occupancy (what capacity LO reads of them)."""
    return slots.any(axis=0).astype(np.uint8)


def dlo_cpg_policy(dlo: DloPredictor, state: PodState) -> PodDecision:
    """Best DLO of the learned predictor on the copy-paste + gravity post masks."""
    values = []
    for view in state.views:
        posts, _ = _cpg(view)
        k = len(posts)
        values.append(dlo.predict_batch([view.pre_rgb] * k, [view.pre_slots] * k, posts,
                                        view.query.bin_width_m))
    return _flat_argmax(values)


def forest_policy(engine: ForesightEngine, steps: int, samples: int, objective: Objective,
                  state: PodState, value_head: PodValueHead | None = None) -> PodDecision:
    """planner_node's pod rule: every candidate of every bin in one batched call
    (``ForesightEngine.predict_pod``), the values of ``online.pod_inputs.pod_values`` (and of
    the value head, when given), then ``planning.choose_pod``. The decision carries every
    candidate's features (``online.pod_value.candidate_features``)."""
    views = state.views
    preds = engine.predict_pod([v.query for v in views], [v.candidates for v in views],
                               steps=steps, samples=samples, seed=0)
    pre = [v.query.pre_labels for v in views]
    widths = [v.query.bin_width_m for v in views]
    confidence = [[p.confidence for p in per] for per in preds]
    if objective.dlo == 'value' and value_head is None:
        raise InvalidInputError("policy forest: the objective ranks by 'value' but no value "
                                'head was given')
    posts = [[p.label_image for p in per] for per in preds]
    values = pod_values(objective, pre, posts,
                        widths, [[p.dlo_m for p in per] for per in preds],
                        [[p.dlo_geometric_m for p in per] for per in preds],
                        value=None if value_head is None else PodValueInputs(
                            value_head, [v.item for v in views],
                            [v.candidates for v in views], confidence))
    features = pod_features(objective, pre, [v.item for v in views], widths,
                            [v.candidates for v in views], values, confidence, posts)
    choice = choose_pod([v.candidates for v in views], values['learned'], confidence,
                        dlo_geometric_m=values['geometric'], dlo_capacity_m=values['capacity'],
                        dlo_value_m=values.get('value'), objective=objective)
    return PodDecision(choice.bin, choice.index,
                       tuple(tuple(float(x) for x in per) for per in values[objective.dlo]),
                       features=tuple(features))


def capacity_score(world: Any, outcome: Any, before: float,
                   widths: tuple[float, float]) -> float:
    """Capacity LO after minus before in the stow's bin; minus the before when it failed."""
    if not outcome.success:
        return -before
    return capacity_from_state(world, widths) - before


def oracle_values(state: PodState, value: str = 'capacity') -> list[list[float]]:
    """Mean score of every candidate of every bin over the oracle's own noise seeds; each
    execution starts from the bin's saved state, which is restored afterwards.

    :param value: 'capacity' (the change of capacity LO in the bin, minus its capacity LO
        before on a failed stow) or 'lo' (closed_loop.stow_score).
    """
    out = []
    for v, view in enumerate(state.views):
        world = state.worlds[v]
        world.restore(view.snapshot)
        before = capacity_from_state(world, state.item_widths)
        per = []
        for k, intent in enumerate(view.candidates):
            scores = []
            for rng in state.oracle_rngs(view.bin, k):
                world.restore(view.snapshot)
                outcome, _ = world.execute(intent, state.spec, rng)
                scores.append(capacity_score(world, outcome, before, state.item_widths)
                              if value == 'capacity' else stow_score(outcome))
            per.append(float(np.mean(scores)))
        world.restore(view.snapshot)
        out.append(per)
    return out


def oracle_policy(state: PodState, value: str = 'capacity') -> PodDecision:
    """Best mean value over the oracle's own execution-noise seeds, over the pod."""
    return _flat_argmax(oracle_values(state, value))


def build_pod_policies(names: Sequence[str], *, engine: ForesightEngine | None = None,
                       dlo: DloPredictor | None = None, steps: int = PLANNER.steps,
                       samples: int = PLANNER.samples,
                       objective: Objective = PLANNER_OBJECTIVE,
                       value_head: PodValueHead | None = None) -> dict[str, PodPolicy]:
    """The named policies (POD_POLICIES); forest needs ``engine`` (and ``value_head`` when
    the objective ranks by 'value'), dlo_cpg ``dlo``."""
    simple: dict[str, PodPolicy] = {
        'random': random_policy, 'heuristic_emptiest': emptiest_policy,
        'heuristic_first_fit': first_fit_policy, 'heuristic_best_fit': best_fit_policy,
        'cp_gravity': partial(cpg_policy, objective), 'oracle': oracle_policy,
        'oracle_lo': partial(oracle_policy, value='lo')}
    out: dict[str, PodPolicy] = {}
    for name in names:
        if name in simple:
            out[name] = simple[name]
        elif name == 'dlo_cpg':
            if dlo is None:
                raise InvalidInputError('policy dlo_cpg: needs a DLO predictor')
            out[name] = partial(dlo_cpg_policy, dlo)
        elif name == 'forest':
            if engine is None:
                raise InvalidInputError('policy forest: needs a world model')
            out[name] = partial(forest_policy, engine, steps, samples, objective,
                                value_head=value_head)
        else:
            raise InvalidInputError(f'policy {name!r}: expected one of '
                                    f'{", ".join(POD_POLICIES)}')
    return out


@dataclass
class PodStow:
    """One executed stow of a pod (JSON-ready through to_dict)."""

    policy: str
    pod: int
    step: int
    bin: int
    bins_open: int              # bins that could take the item
    candidates: int             # candidates over the pod
    mode: str
    success: bool
    reason: str
    dlo_m: float
    score_m: float
    lo_before_m: float
    lo_after_m: float
    decision_ms: float
    item_width_m: float
    intent: list[float]
    choice: int = 0             # index into all candidates of the pod, bin by bin
    pod_fill: float = 0.0       # occupied share of the pod's total opening width before it
    modes: list[int] = field(default_factory=list)       # every candidate's mode
    values: list[float] = field(default_factory=list)    # what the policy ranked by
    oracle_values: list[float] = field(default_factory=list)   # with judge
    features: np.ndarray | None = None   # (all candidates, F), in memory only

    def to_dict(self) -> dict:
        """JSON-ready, without the features; the per-candidate lists only where judged."""
        return compact_stow(dict(self.__dict__))


def compact_stow(d: dict) -> dict:
    """A stow's record as metrics.json keeps it: no features; the per-candidate modes and
    values only beside the oracle's values (a judged run)."""
    d.pop('features', None)
    if not d.get('oracle_values'):
        for key in ('modes', 'values', 'oracle_values'):
            d.pop(key, None)
    return d


def _fits(world: Any, spec: Any, max_items: int) -> bool:
    if len(world.items) >= max_items or not _opening_fits(world, spec):
        return False
    return sum(b - a for a, b in world.free_gaps()) >= spec.width_m * CM + _MARGIN_CM


def _opening_fits(world: Any, spec: Any) -> bool:
    depth = getattr(spec, 'depth_m', None)
    return (spec.height_m * CM <= world.H - _MARGIN_CM
            and spec.width_m * CM <= world.W - _MARGIN_CM
            and (depth is None or depth <= getattr(world, 'D', np.inf) - 0.02))


def _next_item(eng, items: np.random.Generator, cell, worlds: Sequence[Any]) -> Any:
    """The stream's next item that some bin's opening admits (empty or not): items no bin of
    the pod could ever take are skipped, the same for every policy."""
    for _ in range(50):
        spec = eng.sample_item(items, cell)
        if any(_opening_fits(w, spec) for w in worlds):
            return spec
    return None


def _observe(eng, cfg: PodConfig, pod: int, b: int, version: int, world, spec, induct,
             cell, textures: dict, step: int) -> BinView:
    rgb, labels, _ = eng.render_bin(world, cfg.height_px,
                                    seeded(cfg.seed, POD_TAG, pod, b, version, RENDER),
                                    textures, cell)
    query = StowQuery(f'pod-{cfg.seed}-{pod}-{step}-bin{b}', rgb, labels, induct, spec.props,
                      world.bin.width_m, world.bin.height_m)
    got = plan_inputs(rgb, labels, induct, induct_px_per_m=cfg.induct_px_per_m,
                      bin_width_m=world.bin.width_m, bin_height_m=world.bin.height_m,
                      positions=cfg.positions, sweeps=cfg.sweeps, resolution=GRID)
    return BinView(b, query, got.pre_slots, got.pre_rgb, got.item, got.candidates,
                   world.snapshot())


def build_pod(cfg: PodConfig, pod: int) -> tuple[Engine, Any, list[Any]]:
    """The pod's engine, cell and pre-filled bin worlds (the caller closes them)."""
    eng = engine_named(cfg.engine)
    cell = cfg.cell(pod)
    worlds = []
    for b in range(cfg.bins):
        rng = seeded(cfg.seed, POD_TAG, pod, b)
        world = eng.new_world(rng, cell, None)
        eng.fill_bin(world, rng, cell)
        worlds.append(world)
    return eng, cell, worlds


def run_pod(cfg: PodConfig, pod: int, name: str, policy: PodPolicy, *,
            frames: list | None = None) -> tuple[list[PodStow], dict]:
    """Fill one pod under one policy.

    :param frames: when a list, each stow appends (bin, pre-stow rgb of that bin, intent,
        success) for the pod picture.
    :returns: the stows and the pod summary (items stowed, failed, end reason, LO left).
    """
    eng, cell, worlds = build_pod(cfg, pod)
    try:
        return _fill(cfg, pod, name, policy, eng, cell, worlds, frames)
    finally:
        for w in worlds:
            eng.close(w)


def _fill(cfg, pod, name, policy, eng, cell, worlds, frames):
    items = seeded(cfg.seed, POD_TAG, pod, ITEMS)
    catalogue = seeded(cfg.seed, POD_TAG, pod, CATALOGUE)
    draws = [eng.sample_item(catalogue, cell).width_m for _ in range(CATALOGUE_DRAWS)]
    widths = (float(min(draws)), float(max(draws)))
    textures: list[dict] = [{} for _ in worlds]
    versions = [0] * len(worlds)
    open_bins = [True] * len(worlds)
    stows: list[PodStow] = []
    end = 'budget'
    start_items = sum(len(w.items) for w in worlds)
    for step in range(cfg.budget):
        spec = _next_item(eng, items, cell, worlds)
        if spec is None:
            end = 'no item fits an opening'
            break
        able = [b for b, w in enumerate(worlds) if open_bins[b] and _fits(w, spec, cfg.max_items)]
        if not able:
            end = 'no bin can take the item'
            break
        induct = eng.render_induct(worlds[able[0]], spec,
                                   seeded(cfg.seed, POD_TAG, pod, step, INDUCT), cell)
        views = []
        for b in able:
            try:
                views.append(_observe(eng, cfg, pod, b, versions[b], worlds[b], spec, induct,
                                      cell, textures[b], step))
            except ForestError:
                continue   # the planner cannot read this bin (e.g. no item in the induct)
        if not views:
            end = 'observation failed'
            break
        pod_fill = 1.0 - (sum(b - a for w in worlds for a, b in w.free_gaps())
                          / sum(w.W for w in worlds))
        state = PodState(pod, step, views, spec, cfg.seed, cfg.oracle_seeds,
                         [worlds[v.bin] for v in views], widths)
        t0 = time.perf_counter()
        decision = policy(state)
        decision_ms = (time.perf_counter() - t0) * 1e3
        judged: list[float] = []
        if cfg.judge:
            judged = ([v for per in decision.values for v in per] if name == 'oracle'
                      else [v for per in oracle_values(state) for v in per])
        view = views[decision.view]
        intent = view.candidates[decision.index]
        world = worlds[view.bin]
        world.restore(view.snapshot)
        outcome, _ = world.execute(intent, spec, seeded(cfg.seed, POD_TAG, pod, step, NOISE))
        if frames is not None:
            frames.append((view.bin, view.query.pre_rgb, intent, bool(outcome.success)))
        versions[view.bin] += 1
        if not outcome.success:
            open_bins[view.bin] = False
        stows.append(PodStow(
            policy=name, pod=pod, step=step, bin=view.bin, bins_open=len(views),
            candidates=sum(len(v.candidates) for v in views),
            mode='sweep' if intent.mode == StowMode.SWEEP_INSERT else 'direct',
            success=bool(outcome.success), reason=outcome.reason,
            dlo_m=float(outcome.lo_after_m - outcome.lo_before_m), score_m=stow_score(outcome),
            lo_before_m=float(outcome.lo_before_m), lo_after_m=float(outcome.lo_after_m),
            decision_ms=decision_ms, item_width_m=float(spec.width_m),
            intent=[float(x) for x in intent.as_vector()],
            choice=sum(len(v.candidates) for v in views[:decision.view]) + decision.index,
            pod_fill=float(pod_fill),
            modes=[int(c.mode) for v in views for c in v.candidates],
            values=[float(x) for per in decision.values for x in per],
            oracle_values=[float(x) for x in judged],
            features=None if decision.features is None else np.concatenate(decision.features)))
    lo_end = sum(lo_from_state(w) for b, w in enumerate(worlds) if open_bins[b])
    summary = {'policy': name, 'pod': pod, 'bins': len(worlds),
               'bin_widths_m': [float(w.bin.width_m) for w in worlds],
               'start_items': start_items, 'stows': len(stows),
               'items': sum(s.success for s in stows), 'failed': sum(not s.success for s in stows),
               'closed_bins': sum(not o for o in open_bins), 'end': end, 'lo_end_m': lo_end}
    return stows, summary


def _pod_job(pod: int, *, cfg: PodConfig,
             policies: Mapping[str, PodPolicy] | None = None) -> list[tuple]:
    chosen = worker_policies() if policies is None else policies
    out = []
    for name, policy in chosen.items():
        t0 = time.perf_counter()
        frames: list = []
        stows, summary = run_pod(cfg, pod, name, policy, frames=frames)
        summary['seconds'] = time.perf_counter() - t0
        out.append((stows, summary, frames))
    return out


def run_pods(cfg: PodConfig, make_policies: Callable[[], Mapping[str, PodPolicy]], *,
             workers: int = 1, progress: bool = True
             ) -> tuple[list[PodStow], list[dict], dict[int, dict[str, list]]]:
    """Every policy of ``make_policies()`` on every pod of ``cfg``, pods in parallel.

    :returns: all stows and all pod summaries, in (pod, policy) order, and per pod and
        policy the frames of run_pod (for the pod picture).
    """
    cfg.validate()
    if workers < 1:
        raise InvalidInputError(f'workers: expected >= 1, got {workers}')
    pods = range(cfg.first_pod, cfg.first_pod + cfg.pods)
    stows: list[PodStow] = []
    summaries: list[dict] = []
    frames: dict[int, dict[str, list]] = {}
    with OrderedPool(workers, initializer=init_policy_worker, initargs=(make_policies,)) as pool:
        job = partial(_pod_job, cfg=cfg, policies=None if pool.parallel else make_policies())
        for per_policy in tqdm(pool.imap(job, pods), total=len(pods), unit='pod',
                               desc='forest plan-eval --pod', disable=not progress):
            for s, summary, f in per_policy:
                stows += s
                summaries.append(summary)
                frames.setdefault(summary['pod'], {})[summary['policy']] = f
    return stows, summaries, frames


def ranking_dataset(stows: Sequence[PodStow]) -> dict[str, np.ndarray]:
    """The judged stows that carry features, as a value head's training data: x (N, F), the
    oracle's values y (N,) (m), group (N,) (one id per state), mode (N,)."""
    xs, ys, gs, ms = [], [], [], []
    for i, s in enumerate(stows):
        if s.features is None or len(s.oracle_values) != len(s.features):
            continue
        xs.append(s.features)
        ys.append(np.asarray(s.oracle_values, np.float32))
        gs.append(np.full(len(s.features), i, np.int64))
        ms.append(np.asarray(s.modes, np.int8))
    if not xs:
        raise InvalidInputError('ranking_dataset: no judged stow with features (run the '
                                'forest policy with judge on)')
    return {'x': np.concatenate(xs), 'y': np.concatenate(ys), 'group': np.concatenate(gs),
            'mode': np.concatenate(ms)}
