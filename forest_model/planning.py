# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The reference planner's logic: candidate intents from the pre-stow masks, and the choice.

Candidates follow the workcell's (and the simulator's) conventions: a placement box resting
on the floor and as tall as the item plus a margin; direct inserts inside free floor gaps
wide enough for the item; sweeps that start at a wall or in the widest gap and push towards
the side with more free room, the placement box at the sweep's start side.

``plan_inputs`` is the one way from what the cameras see to the candidates: planner_node (both
modes, through ``online.pod_inputs.propose_for_bin``), the closed loop and the pod protocol
(``evaluation.closed_loop``, ``evaluation.pod``) all call it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.geometry import capacity_from_masks
from forest_model.geometry.candidates import free_gaps, propose_candidates
from forest_model.settings import check, setting
from forest_model.stage1.build import prepare_pre_state
from forest_model.stage1.canonical import INDUCT_THRESHOLD, station_item_mask
from forest_model.types import ItemDimensions, StowIntent, StowMode

__all__ = ['DLO_SOURCES', 'PLANNER', 'PLANNER_OBJECTIVE', 'PLAN_GRID', 'POD_OBJECTIVE',
           'BinInputs', 'Choice', 'Objective', 'PlannerConfig', 'PodChoice', 'choose',
           'choose_pod', 'free_gaps', 'plan_inputs', 'propose_candidates']

#: The side (px) of the square grid the planner lays out candidates on (their boxes are
#: normalized): planner_node's default (parameter ``plan_grid_px``), the closed loop's and the
#: pod protocol's, and the grid the pod value head was fit on.
PLAN_GRID = 64


@dataclass(frozen=True)
class BinInputs:
    """What the planner proposes from in one bin, on its (R, R) grid, and what it proposed."""

    pre_slots: np.ndarray      # (S, R, R) bool, slot 0 empty, then the items in label order
    pre_rgb: np.ndarray        # (R, R, 3) uint8
    item: np.ndarray           # (R, R) bool canonical item, R columns = the bin width
    candidates: list[StowIntent]


def plan_inputs(pre_rgb: np.ndarray, pre_labels: np.ndarray, induct_rgb: np.ndarray, *,
                induct_px_per_m: float, bin_width_m: float, bin_height_m: float,
                positions: int, sweeps: int, threshold: float = INDUCT_THRESHOLD,
                resolution: int = PLAN_GRID, side_rgb: np.ndarray | None = None,
                dimensions: ItemDimensions | None = None) -> BinInputs:
    """The pre-stow state (``stage1.build.prepare_pre_state``), the canonical item seen by the
    induct station (``stage1.canonical.item_from_station``: the side view where there is one,
    else the top view with the catalogue's edges) and the candidates proposed from them
    (``propose_candidates``), in that order; InvalidInputError (a ForestError) when the
    images cannot be used."""
    pre_slots, small_rgb = prepare_pre_state(pre_rgb, pre_labels, resolution)
    item = station_item_mask(induct_rgb, side_rgb=side_rgb, dimensions=dimensions,
                             induct_px_per_m=induct_px_per_m, threshold=threshold,
                             bin_width_m=bin_width_m, bin_height_m=bin_height_m,
                             resolution=resolution)
    return BinInputs(pre_slots, small_rgb, item,
                     propose_candidates(pre_slots, item, positions=positions, sweeps=sweeps))


#: The DLO an objective ranks by: the learned DLO predictor's on the predicted masks, the
#: geometric LO change of the predicted masks, or their change of capacity LO (the free gaps
#: weighted by the share of the catalogue's items that fit them: geometry.capacity_from_gaps),
#: or the pod value head's (online/pod_value.py: a candidate's value in meters of capacity LO,
#: learned from executed branches).
DLO_SOURCES = ('learned', 'geometric', 'capacity', 'value')


@dataclass(frozen=True)
class Objective:
    """What the planner maximizes over the candidates of one stow.

    score = DLO (m, higher = less space used; learned or geometric)
    + confidence_weight * confidence - sweep_cost_m * [the candidate is a sweep].
    The default is planner_node's rule: the geometric DLO of the predicted masks, 0.02 m per
    unit of confidence, no sweep cost. (Until 2026-12-15 it ranked by the learned DLO, which
    stows 0.135 [0.030, 0.250] fewer items per bin in the closed loop:
    docs/experiments/2026-12-15-closed-loop-objective.md.)
    """

    dlo: str = setting('geometric', "the DLO the choice ranks by: 'geometric' (the LO change "
                       "of the predicted masks) or 'learned' (the DLO predictor's on the "
                       'predicted masks; it stows fewer items in the closed loop)',
                       choices=DLO_SOURCES)
    confidence_weight: float = setting(0.02, 'meters of DLO traded for a confidence of 1',
                                       low=0.0, metavar='M')
    sweep_cost_m: float = setting(0.0, "meters subtracted from a sweep candidate's score",
                                  low=0.0, metavar='M')
    item_width_min_m: float = setting(0.015, "the catalogue's smallest item width (m), for "
                                      "the 'capacity' DLO", low=0.001, high=5.0, metavar='M')
    item_width_max_m: float = setting(0.30, "the catalogue's largest item width (m), for the "
                                      "'capacity' DLO", low=0.001, high=5.0, metavar='M')

    def __post_init__(self) -> None:
        check(self, 'objective.')
        if not self.item_width_min_m < self.item_width_max_m:
            raise InvalidInputError(f'objective.item_width_min_m ({self.item_width_min_m:g}) '
                                    f'must be below item_width_max_m '
                                    f'({self.item_width_max_m:g})')

    @property
    def item_widths_m(self) -> tuple[float, float]:
        return (float(self.item_width_min_m), float(self.item_width_max_m))

    def capacity_dlo(self, pre_labels: np.ndarray, post_labels: Sequence[np.ndarray],
                     bin_width_m: float) -> list[float]:
        """Each candidate's change of capacity LO (m): its predicted label image's against
        the observed pre-stow label image, both spanning the opening wall to wall."""
        before = capacity_from_masks(pre_labels, bin_width_m, self.item_widths_m)
        return [capacity_from_masks(p, bin_width_m, self.item_widths_m) - before
                for p in post_labels]

    def ranked(self, dlo_m: Sequence[float], dlo_geometric_m: Sequence[float] | None = None,
               dlo_capacity_m: Sequence[float] | None = None,
               dlo_value_m: Sequence[float] | None = None) -> Sequence[float]:
        """The DLO this objective ranks by, of those given."""
        ranked = {'learned': dlo_m, 'geometric': dlo_geometric_m, 'capacity': dlo_capacity_m,
                  'value': dlo_value_m}[self.dlo]
        if ranked is None:
            raise InvalidInputError(f'choose: the objective ranks by {self.dlo} DLO, but no '
                                    f'dlo_{self.dlo}_m was given')
        return ranked

    def score(self, intents: Sequence[StowIntent], dlo_m: Sequence[float],
              confidence: Sequence[float], *, dlo_geometric_m: Sequence[float] | None = None,
              dlo_capacity_m: Sequence[float] | None = None,
              dlo_value_m: Sequence[float] | None = None) -> np.ndarray:
        """(K,) score of every candidate (see the class; -inf where its ranked DLO is not
        finite); ``choose`` picks the best of them."""
        conf = np.asarray(confidence, dtype=np.float64)
        dlo = np.asarray(self.ranked(dlo_m, dlo_geometric_m, dlo_capacity_m, dlo_value_m),
                         dtype=np.float64)
        if len(intents) == 0 or dlo.shape != (len(intents),) or conf.shape != dlo.shape:
            raise InvalidInputError(f'choose: {len(intents)} intents, {dlo.shape} {self.dlo} '
                                    f'DLO, {conf.shape} confidence')
        sweep = np.array([i.mode == StowMode.SWEEP_INSERT for i in intents])
        score = dlo + self.confidence_weight * np.nan_to_num(conf)
        if self.sweep_cost_m:
            score = score - self.sweep_cost_m * sweep
        return np.where(np.isfinite(dlo), score, -np.inf)

    def describe(self) -> str:
        """The score's terms in words, e.g. 'learned DLO + 0.02 x confidence'."""
        text = f'{self.dlo} DLO + {self.confidence_weight:g} x confidence'
        if self.sweep_cost_m:
            text += f' - {self.sweep_cost_m:g} m per sweep'
        return text

    def to_dict(self) -> dict:
        """Plain data, as the planner's choice log and plan-eval's metrics record it."""
        out = {'dlo': self.dlo, 'confidence_weight': float(self.confidence_weight),
               'sweep_cost_m': float(self.sweep_cost_m)}
        if self.dlo == 'capacity':
            out['item_widths_m'] = list(self.item_widths_m)
        return out


#: planner_node's default objective (forest_ros/params.py, table 'planner').
PLANNER_OBJECTIVE = Objective()
#: planner_node's default objective of pod stows (parameters pod_*) and `forest plan-eval
#: --pod`'s: the capacity DLO of the predicted masks, 0.02 m per unit of confidence, 0.02 m
#: per sweep (chosen on validation pods: docs/experiments/2026-12-23-pod-decision.md).
POD_OBJECTIVE = Objective(dlo='capacity', sweep_cost_m=0.02)


@dataclass(frozen=True)
class PlannerConfig:
    """How many candidates the planner proposes per stow and how it asks FOREST about them
    (planner_node's parameters, `forest plan-eval`'s FOREST policies)."""

    positions: int = setting(5, 'direct-insert candidate positions per stow', low=1, high=16,
                             metavar='N')
    sweeps: int = setting(3, 'sweep-insert candidates per stow', low=0, high=16, metavar='N')
    steps: int = setting(
        2, "diffusion steps per planning call. Each insert runs the last strength x steps of "
        "them from its slot prior (the checkpoint's SDEdit strengths): at 2 steps and "
        'strength 0.4 a direct insert starts at t = 0 and comes back as its placement prior, '
        "at 0.8 a sweep insert jumps from pure noise. The node's own 16 x 10 stowed fewer "
        'items on validation bins (-0.09 [-0.18, -0.02] per bin, docs/experiments/'
        '2026-12-18-speed.md)', low=1, high=1000, metavar='N')
    samples: int = setting(4, 'samples per candidate (K = 8 x 4 at 2 steps answers in about '
                           '0.2 s on a 2-core CPU, 8 x 16 at 10 steps in 0.8 s; '
                           'bench/bench_ros.py)', low=1, high=16, metavar='N')

    def __post_init__(self) -> None:
        check(self, 'planner.')


#: planner_node's defaults.
PLANNER = PlannerConfig()


@dataclass(frozen=True)
class Choice:
    """The chosen candidate and why."""

    index: int
    score: float
    reason: str


def choose(intents: Sequence[StowIntent], dlo_m: Sequence[float], confidence: Sequence[float],
           *, dlo_geometric_m: Sequence[float] | None = None,
           dlo_capacity_m: Sequence[float] | None = None,
           dlo_value_m: Sequence[float] | None = None,
           objective: Objective = PLANNER_OBJECTIVE) -> Choice:
    """Pick the candidate with the best score under ``objective`` (see Objective).

    :param dlo_m: (K,) learned DLO of every candidate's prediction (m).
    :param confidence: (K,) sample agreement in [0, 1]; NaN counts as 0.
    :param dlo_geometric_m: (K,) geometric DLO of the predicted masks (m); needed when the
        objective ranks by it. A candidate whose ranked DLO is not finite is never chosen.
    :param dlo_capacity_m: (K,) capacity DLO of the predicted masks (Objective.capacity_dlo);
        needed when the objective ranks by it.
    :param dlo_value_m: (K,) the value head's values (m); needed when the objective ranks by
        them.
    """
    conf = np.asarray(confidence, dtype=np.float64)
    dlo = np.asarray(objective.ranked(dlo_m, dlo_geometric_m, dlo_capacity_m, dlo_value_m),
                     dtype=np.float64)
    sweep = np.array([i.mode == StowMode.SWEEP_INSERT for i in intents])
    score = objective.score(intents, dlo_m, confidence, dlo_geometric_m=dlo_geometric_m,
                            dlo_capacity_m=dlo_capacity_m, dlo_value_m=dlo_value_m)
    if not np.isfinite(score).any():
        raise InvalidInputError(f'choose: no candidate has a finite predicted {objective.dlo} '
                                'DLO')
    best = int(np.argmax(score))
    order = np.argsort(-score)

    def terms(k: int) -> str:
        text = f'{objective.dlo} DLO {dlo[k]:+.3f} m, confidence {conf[k]:.2f}'
        if objective.sweep_cost_m and sweep[k]:
            text += f', sweep cost {objective.sweep_cost_m:g} m'
        return text

    mode = 'sweep insert' if sweep[best] else 'direct insert'
    x1, _, x2, _ = intents[best].placement_box
    reason = (f'candidate {best} ({mode} at x={0.5 * (x1 + x2):.2f}): score '
              f'{score[best]:+.3f} m ({terms(best)}), best of {len(intents)} by '
              f'{objective.describe()}')
    if len(intents) > 1:
        runner = int(order[1])
        reason += f'; next: candidate {runner}, score {score[runner]:+.3f} m ({terms(runner)})'
    return Choice(best, float(score[best]), reason)


@dataclass(frozen=True)
class PodChoice:
    """The chosen (bin, candidate) of a pod decision and why."""

    bin: int          # index into the pod's bins
    index: int        # index into that bin's candidates
    flat_index: int   # index into all candidates, bin by bin
    score: float
    reason: str


def choose_pod(intents: Sequence[Sequence[StowIntent]], dlo_m: Sequence[Sequence[float]],
               confidence: Sequence[Sequence[float]], *,
               dlo_geometric_m: Sequence[Sequence[float]] | None = None,
               dlo_capacity_m: Sequence[Sequence[float]] | None = None,
               dlo_value_m: Sequence[Sequence[float]] | None = None,
               objective: Objective = PLANNER_OBJECTIVE,
               bin_names: Sequence[str] | None = None) -> PodChoice:
    """Pick one candidate among every candidate of every bin of a pod, under ``objective``.

    DLO is in meters in every bin, so the candidates of different bins are ranked on one
    scale: the pod's choice is ``choose`` over all of them, bin by bin.

    :param intents: per bin its candidates (a bin that cannot take the item has none).
    :param dlo_m, confidence, dlo_geometric_m, dlo_capacity_m, dlo_value_m: per bin, per
        candidate (as ``choose``).
    """
    sizes = [len(i) for i in intents]
    if sum(sizes) == 0:
        raise InvalidInputError('choose_pod: no bin has a candidate')
    for name, values in (('dlo_m', dlo_m), ('confidence', confidence),
                         ('dlo_geometric_m', dlo_geometric_m),
                         ('dlo_capacity_m', dlo_capacity_m), ('dlo_value_m', dlo_value_m)):
        if values is not None and [len(v) for v in values] != sizes:
            raise InvalidInputError(f'choose_pod: {name} per bin {[len(v) for v in values]}, '
                                    f'candidates per bin {sizes}')
    flat = [c for per in intents for c in per]
    owner = [(b, k) for b, n in enumerate(sizes) for k in range(n)]
    def flat_of(values):
        return None if values is None else [float(v) for per in values for v in per]
    choice = choose(flat, flat_of(dlo_m), flat_of(confidence),
                    dlo_geometric_m=flat_of(dlo_geometric_m),
                    dlo_capacity_m=flat_of(dlo_capacity_m),
                    dlo_value_m=flat_of(dlo_value_m), objective=objective)
    b, k = owner[choice.index]
    names = list(bin_names) if bin_names is not None else [str(i) for i in range(len(sizes))]
    reason = (f'bin {names[b]}, ' + choice.reason.replace(
        f'candidate {choice.index} ', f'candidate {k} ', 1)
        + f' ({len(flat)} candidates in {sum(n > 0 for n in sizes)} bins)')
    return PodChoice(b, k, choice.index, choice.score, reason)
