# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Ranking on branched stows: how well each method orders the alternatives of one pre-stow
state the way the physics did (``forest sim --branches K``; scored by ``forest eval`` when
its bags hold branches).

Protocol, per branched state (a group of at least two branches of one pre-stow state):

- the inputs are what planner_node has before the stow: the pre-stow image and label map
  and the induct image of the group's branch 0, prepared on the 64 x 64 grid
  (``stage1.build.prepare_pre_state``, ``stage1.canonical.item_from_station`` at the
  cell's induct scale), and the branches' intents as the candidates;
- a branch's *realized value* is the simulator's: its DLO (LO after minus LO before, m), or
  minus the LO before when it failed (``closed_loop.score_of``, the closed loop's score);
- each method gives every candidate a value (higher = better); per state we score the
  Spearman correlation of its values with the realized ones (states where either is
  constant are left out of the mean), top-1 (its best is a best realized branch) and regret
  (best realized value minus that of its pick, m); a state whose branches all came out the
  same (often: every sweep of a full bin leaves its LO unchanged) ranks nothing and is left
  out;
- ``oracle``: the value of executing each candidate once more from the same state with
  independent noise (StowBranch.repeat_*), ranked against the realized values: the ceiling
  of any predictor, since outcomes are noisy;
- by mode: among the direct-insert candidates of a state, among its sweeps (states with at
  least two of that mode), among all; by the pre-stow fill (occupied share of the opening's
  columns, FILL_BUCKETS). Intervals: 95 % bootstrap over bins (a bin's states share items).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr
from tqdm import tqdm

from forest_model.bag import TOPICS, bag_info, iter_events
from forest_model.dlo import DloPredictor
from forest_model.errors import InvalidInputError
from forest_model.evaluation.closed_loop import GRID, cpg_posts, score_of
from forest_model.evaluation.metrics import paired_bootstrap
from forest_model.online.engine import Foresight, ForesightEngine, StowQuery
from forest_model.online.pod_inputs import pod_features, pod_values
from forest_model.online.pod_value import PodValueHead
from forest_model.planning import PLANNER, PLANNER_OBJECTIVE, Objective
from forest_model.stage1.build import prepare_pre_state
from forest_model.stage1.canonical import INDUCT_THRESHOLD, station_item_mask
from forest_model.types import StowEvent, StowIntent, StowMode

__all__ = ['FILL_BUCKETS', 'RANKING_MODES', 'BranchedState', 'ForestView', 'branched_states',
           'has_branches', 'rank_methods', 'ranking_data', 'ranking_metrics', 'ranking_rows']

RANKING_MODES = ('direct_insert', 'sweep_insert', 'all')
FILL_BUCKETS = (('fill < 0.4', -1.0, 0.4), ('fill 0.4-0.6', 0.4, 0.6), ('fill >= 0.6', 0.6, 2.0))


@dataclass
class BranchedState:
    """One pre-stow state and its executed branches, as the planner sees it."""

    group_id: str
    bin_id: str
    query: StowQuery
    pre_slots: np.ndarray        # (S, GRID, GRID) bool, slot 0 empty
    pre_rgb: np.ndarray          # (GRID, GRID, 3) uint8
    item: np.ndarray             # (GRID, GRID) bool, read from the induct image
    candidates: list[StowIntent]
    realized: np.ndarray         # (K,) the simulator's value of each branch (m)
    repeat: np.ndarray           # (K,) the same intent executed again (m)
    fill: float                  # occupied share of the opening's columns before the stow


def has_branches(bags: Sequence[str | Path]) -> bool:
    """True when any of the bags holds branched stows (its /stow/branch topic)."""
    return any(TOPICS['branch'].name in bag_info(bag).topics for bag in bags)


def _state(members: list[StowEvent], induct_px_per_m: float, threshold: float
           ) -> BranchedState:
    first = members[0]
    pre_slots, small_rgb = prepare_pre_state(first.pre_rgb, first.pre_labels, GRID)
    item = station_item_mask(first.induct_rgb, side_rgb=first.induct_side_rgb,
                             dimensions=first.dimensions, induct_px_per_m=induct_px_per_m,
                             bin_width_m=first.bin_width_m, bin_height_m=first.bin_height_m,
                             resolution=GRID, threshold=threshold)
    query = StowQuery(first.stow_id, first.pre_rgb, first.pre_labels, first.induct_rgb,
                      first.props, first.bin_width_m, first.bin_height_m,
                      side_rgb=first.induct_side_rgb, dimensions=first.dimensions)
    realized = np.array([score_of(e.success, e.lo_before_m, e.lo_after_m) for e in members])
    repeat = np.array([score_of(e.branch.repeat_success, e.lo_before_m,
                              e.branch.repeat_lo_after_m) for e in members])
    return BranchedState(first.branch.group_id, first.bin_id, query, pre_slots, small_rgb,
                         item, [e.intent for e in members], realized, repeat,
                         float(pre_slots.any(axis=(0, 1)).mean()))


def branched_states(bags: Sequence[str | Path], *, induct_px_per_m: float,
                    induct_threshold: float = INDUCT_THRESHOLD
                    ) -> tuple[list[BranchedState], dict]:
    """The branched states of the bags (groups of >= 2 branches whose item the induct image
    shows), and counts of what was left out."""
    groups: dict[str, list[StowEvent]] = {}
    for bag in bags:
        for ev in iter_events(bag):
            if ev.branch is None:
                continue
            ev.post_rgb = ev.post_labels = None   # not needed: keep memory flat
            groups.setdefault(ev.branch.group_id, []).append(ev)
    states, unread, single = [], 0, 0
    for members in groups.values():
        members.sort(key=lambda e: e.branch.index)
        if len(members) < 2 or members[0].branch.index != 0:
            single += 1
            continue
        try:
            states.append(_state(members, induct_px_per_m, induct_threshold))
        except InvalidInputError:
            unread += 1
    return states, {'groups': len(groups), 'states': len(states),
                    'fewer_than_two_branches': single, 'item_not_read': unread}


# --------------------------------------------------------------------------- methods
#: A ranking method: a state -> (K,) values of its candidates (higher = better).
Method = Callable[[BranchedState], np.ndarray]


def leftmost_values(state: BranchedState) -> np.ndarray:
    """The leftmost rule as a ranking: direct inserts left to right, then the sweeps in
    their proposal order (its pick is closed_loop.heuristic_policy's)."""
    out = []
    for k, c in enumerate(state.candidates):
        direct = c.mode == StowMode.DIRECT_INSERT
        out.append(-float(c.placement_box[0]) if direct else -2.0 - k)
    return np.array(out)


def cpg_values(state: BranchedState) -> np.ndarray:
    """Geometric DLO of the copy-paste + gravity post masks (the node's item)."""
    return cpg_posts(state.pre_slots, state.item, state.candidates, state.query.bin_width_m)[1]


def dlo_cpg_values(dlo: DloPredictor, state: BranchedState) -> np.ndarray:
    """The DLO predictor on the copy-paste + gravity post masks."""
    posts, _ = cpg_posts(state.pre_slots, state.item, state.candidates,
                         state.query.bin_width_m)
    k = len(posts)
    return np.asarray(dlo.predict_batch([state.pre_rgb] * k, [state.pre_slots] * k, posts,
                                        state.query.bin_width_m), dtype=np.float64)


class ForestView:
    """FOREST's predictions of a state's candidates at planner_node's sampling (one batched
    ``ForesightEngine.predict`` call, made once per state for every FOREST method), and what
    the planner derives from them: the objective's scores and the value head's features."""

    def __init__(self, engine: ForesightEngine, steps: int = PLANNER.steps,
                 samples: int = PLANNER.samples, objective: Objective = PLANNER_OBJECTIVE, *,
                 keep_features: bool = False):
        """:param keep_features: compute and keep every predicted state's features (small:
            K x F floats), so that ranking_data after ranking_rows predicts nothing again."""
        self.engine, self.steps, self.samples, self.objective = engine, steps, samples, objective
        self.keep_features = keep_features
        self._key: str | None = None
        self._preds: list[Foresight] = []
        self._features: dict[str, np.ndarray] = {}

    def predictions(self, state: BranchedState) -> list[Foresight]:
        if self._key != state.group_id:
            self._preds = self.engine.predict(state.query, state.candidates, steps=self.steps,
                                              samples=self.samples, seed=0)
            self._key = state.group_id
            if self.keep_features:
                self._features[state.group_id] = self._features_of(state, self._preds)
        return self._preds

    def scores(self, state: BranchedState, objective: Objective | None = None) -> np.ndarray:
        """planner_node's score (``Objective.score``, what ``choose`` picks by)."""
        preds = self.predictions(state)
        return (objective or self.objective).score(
            state.candidates, [p.dlo_m for p in preds], [p.confidence for p in preds],
            dlo_geometric_m=[p.dlo_geometric_m for p in preds])

    def features(self, state: BranchedState) -> np.ndarray:
        """(K, F) value-head features of the candidates (``online.pod_inputs.pod_features``
        of a pod of one bin, as planner_node computes them)."""
        if state.group_id in self._features:
            return self._features[state.group_id]
        return self._features_of(state, self.predictions(state))

    def _features_of(self, state: BranchedState, preds: list[Foresight]) -> np.ndarray:
        pre, width = [state.query.pre_labels], [state.query.bin_width_m]
        posts = [[p.label_image for p in preds]]
        values = pod_values(self.objective, pre, posts, width, [[p.dlo_m for p in preds]],
                            [[p.dlo_geometric_m for p in preds]])
        return pod_features(self.objective, pre, [state.item], width, [state.candidates],
                            values, [[p.confidence for p in preds]], posts)[0]


def rank_methods(*, view: ForestView | None = None, dlo: DloPredictor | None = None,
                 value_head: PodValueHead | None = None) -> dict[str, Method]:
    """The methods scored (report order): the leftmost rule, CP+G, the DLO predictor on
    CP+G (with ``dlo``); with FOREST's ``view``, its score under planner_node's objective,
    with the learned DLO (when the engine has a DLO predictor) and through a value head (with
    ``value_head``); and the oracle (its values are the repeats)."""
    out: dict[str, Method] = {'heuristic': leftmost_values, 'cp_gravity': cpg_values}
    if dlo is not None:
        out['dlo_cpg'] = lambda s: dlo_cpg_values(dlo, s)
    if view is not None:
        out['forest'] = view.scores
        if view.engine.dlo is not None:
            learned = Objective(dlo='learned',
                                confidence_weight=view.objective.confidence_weight)
            out['forest_learned'] = lambda s: view.scores(s, learned)
        if value_head is not None:
            out['forest_value'] = lambda s: value_head.value(view.features(s))
    out['oracle'] = lambda s: s.repeat
    return out


def ranking_data(states: Sequence[BranchedState], view: ForestView, *,
                 progress: bool = True) -> dict[str, np.ndarray]:
    """A value head's training data (``forest train-value``): per candidate its features,
    its realized value ``y`` (m), the repeat's ``y_repeat``, its state ``group`` and
    ``mode``."""
    x, y, rep, group, mode = [], [], [], [], []
    for g, state in enumerate(tqdm(states, unit='state', desc='ranking data',
                                   disable=not progress)):
        x.append(view.features(state))
        y.append(state.realized)
        rep.append(state.repeat)
        group.append(np.full(len(state.candidates), g))
        mode.append([int(c.mode) for c in state.candidates])
    return {'x': np.concatenate(x).astype(np.float32), 'y': np.concatenate(y),
            'y_repeat': np.concatenate(rep), 'group': np.concatenate(group),
            'mode': np.concatenate(mode).astype(np.int64)}


# --------------------------------------------------------------------------- metrics
def _score(values: np.ndarray, realized: np.ndarray) -> tuple[float, float, float]:
    """(Spearman or NaN, top-1, regret m) of one state's values against the realized ones."""
    v = np.where(np.isfinite(values), values, -np.inf)
    pick = int(np.argmax(v))
    regret = float(realized.max() - realized[pick])
    rho = np.nan
    if np.ptp(realized) > 0 and np.isfinite(values).all() and np.ptp(values) > 0:
        rho = float(spearmanr(values, realized)[0])
    return rho, float(regret <= 1e-9), regret


def ranking_rows(states: Sequence[BranchedState], methods: Mapping[str, Method], *,
                 progress: bool = True) -> list[dict]:
    """Per state, method and mode: its (spearman, top1, regret_m), with bin and fill."""
    rows = []
    for state in tqdm(states, unit='state', desc='ranking', disable=not progress):
        modes = np.array([int(c.mode) for c in state.candidates])
        subsets = {'direct_insert': modes == 0, 'sweep_insert': modes == 1,
                   'all': np.ones(len(modes), dtype=bool)}
        for name, method in methods.items():
            values = np.asarray(method(state), dtype=np.float64)
            if values.shape != state.realized.shape:
                raise InvalidInputError(f'ranking: {name} gave {values.shape} values for '
                                        f'{len(state.candidates)} candidates')
            for mode, keep in subsets.items():
                # fewer than two such candidates, or alternatives that all came out the
                # same: nothing to rank (counted in ranking_detail.inputs)
                if keep.sum() < 2 or np.ptp(state.realized[keep]) <= 1e-9:
                    continue
                rho, top1, regret = _score(values[keep], state.realized[keep])
                rows.append({'state': state.group_id, 'bin': state.bin_id, 'method': name,
                             'mode': mode, 'fill': state.fill, 'spearman': rho,
                             'top1': top1, 'regret_m': regret})
    return rows


def _interval(rows: list[dict], key: str) -> dict:
    vals = [(r[key], r['bin']) for r in rows if np.isfinite(r[key])]
    if not vals:
        return {'mean': None, 'lo': None, 'hi': None, 'states': 0}
    got = paired_bootstrap([v for v, _ in vals], [0.0] * len(vals), [b for _, b in vals])
    return {'mean': got['mean'], 'lo': got['lo'], 'hi': got['hi'], 'states': len(vals)}


def _summary(rows: list[dict]) -> dict:
    if not rows:
        return {'states': 0, 'spearman': None, 'top1': None, 'regret_m': None}
    ci = {k: _interval(rows, k) for k in ('spearman', 'top1', 'regret_m')}
    return {'states': len(rows), **{k: v['mean'] for k, v in ci.items()},
            'interval': {k: [v['lo'], v['hi']] for k, v in ci.items()}}


def ranking_metrics(rows: Sequence[dict], *, reference: str = 'forest') -> dict:
    """``{'ranking': {method: {mode: {spearman, top1, regret_m, states, interval}}},
    'by_fill': {method: {bucket: ...}} (all candidates), 'paired': {reference - other: {top1,
    regret_m}} (all candidates, paired by state)}``."""
    methods = list(dict.fromkeys(r['method'] for r in rows))
    ranking = {m: {mode: _summary([r for r in rows if r['method'] == m and r['mode'] == mode])
                   for mode in RANKING_MODES} for m in methods}
    by_fill = {m: {name: _summary([r for r in rows if r['method'] == m and r['mode'] == 'all'
                                   and lo <= r['fill'] < hi])
                   for name, lo, hi in FILL_BUCKETS} for m in methods}
    paired: dict = {}
    if reference in methods:
        ref = {r['state']: r for r in rows if r['method'] == reference and r['mode'] == 'all'}
        for other in methods:
            if other == reference:
                continue
            mine = [(ref[r['state']], r) for r in rows
                    if r['method'] == other and r['mode'] == 'all' and r['state'] in ref]
            if mine:
                paired[f'{reference} - {other}'] = {
                    k: paired_bootstrap([a[k] for a, _ in mine], [b[k] for _, b in mine],
                                        [a['bin'] for a, _ in mine])
                    for k in ('top1', 'regret_m')}
    return {'ranking': ranking, 'by_fill': by_fill, 'paired': paired}
