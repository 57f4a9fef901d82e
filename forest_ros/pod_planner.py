# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""planner_node's pod mode, between messages and forest_model: a PodStow's bins decoded and
their candidates proposed (``online.pod_inputs.propose_for_bin``, bins that cannot be planned
skipped with the reason), the PredictPod request of every candidate, and the choice over the
pod (``planning.choose_pod``) from its answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools

from forest_interfaces.msg import PlannerChoice, PodStow
from forest_interfaces.srv import PredictPod
import numpy as np

from forest_model.checkpoints import default_value_path
from forest_model.errors import ForestError, InvalidInputError
from forest_model.online.pod_inputs import (
    MAX_POD_BINS,
    PodValueInputs,
    bin_candidates,
    check_pod_query,
    pod_values,
)
from forest_model.online.pod_value import PodValueHead
from forest_model.planning import PLAN_GRID, Objective, choose_pod
from forest_model.types import StowIntent
from forest_ros import convert

__all__ = ['PodPlan', 'plan_pod', 'pod_choice', 'pod_request', 'value_head']


@dataclass
class PodPlan:
    """The candidates of a pod stow: per planned bin its index into the PodStow's bins, its
    candidates and its pre-stow label image; the bins left out and why."""

    msg: PodStow
    bins: list[int] = field(default_factory=list)
    intents: list[list[StowIntent]] = field(default_factory=list)
    pre_labels: list[np.ndarray] = field(default_factory=list)
    items: list[np.ndarray] = field(default_factory=list)   # on the planner's grid
    skipped: list[str] = field(default_factory=list)

    @property
    def candidates(self) -> int:
        return sum(len(i) for i in self.intents)

    def bin_name(self, b: int) -> str:
        return self.msg.bins[b].bin_id or str(b)


def plan_pod(msg: PodStow, *, induct_px_per_m: float, threshold: float, positions: int,
             sweeps: int, resolution: int = PLAN_GRID) -> PodPlan:
    """Propose the candidates of every bin of a pod stow. A bin whose images or size are
    unusable, or in which no candidate fits, is skipped (its reason in ``skipped``);
    InvalidInputError when no bin is left."""
    if not 1 <= len(msg.bins) <= MAX_POD_BINS:
        raise InvalidInputError(f'bins: {len(msg.bins)}, expected 1 to {MAX_POD_BINS}')
    plan = PodPlan(msg)
    induct = convert.image_to_array(msg.induct_image, field='induct_image',
                                    encodings=convert.RGB_ENCODINGS)
    for b, state in enumerate(msg.bins):
        where = f'bin {state.bin_id or b}'
        try:
            rgb = convert.image_to_array(state.pre_image, field='pre_image',
                                         encodings=convert.RGB_ENCODINGS)
            labels = convert.image_to_array(state.pre_masks, field='pre_masks',
                                            encodings=convert.LABEL_ENCODINGS)
            check_pod_query(rgb, labels, state.bin_width_m, state.bin_height_m, field='')
            intents, item = bin_candidates(rgb, labels, induct,
                                           induct_px_per_m=induct_px_per_m,
                                           threshold=threshold, bin_width_m=state.bin_width_m,
                                           bin_height_m=state.bin_height_m,
                                           positions=positions, sweeps=sweeps,
                                           resolution=resolution)
        except ForestError as exc:
            plan.skipped.append(f'{where}: {exc}')
            continue
        plan.bins.append(b)
        plan.intents.append(intents)
        plan.pre_labels.append(labels)
        plan.items.append(item)
    if not plan.bins:
        raise InvalidInputError('no bin can be planned: ' + '; '.join(plan.skipped))
    return plan


def pod_request(plan: PodPlan, *, steps: int, samples: int) -> PredictPod.Request:
    """The PredictPod request of every candidate of the planned bins (the request's bins are
    the planned ones, in order)."""
    msg = plan.msg
    request = PredictPod.Request(header=msg.header, stow_id=msg.stow_id,
                                 induct_image=msg.induct_image, item=msg.item,
                                 bins=[msg.bins[b] for b in plan.bins], steps=int(steps),
                                 samples=int(samples), seed=0)
    request.candidates = [convert.intent_to_msg(i) for per in plan.intents for i in per]
    request.candidate_bin = [g for g, per in enumerate(plan.intents) for _ in per]
    return request


@functools.lru_cache(maxsize=4)
def value_head(path: str = '') -> PodValueHead:
    """The pod value head at ``path`` ('' = the shipped one), loaded once per path
    (CheckpointError, a ForestError, naming what is wrong)."""
    return PodValueHead.load(path or default_value_path())


def pod_choice(plan: PodPlan, response, objective: Objective, *, value_path: str = ''
               ) -> tuple[PlannerChoice, dict]:
    """The planner/choice of a successful PredictPod answer, and its record for the choice
    log (the objective 'value' ranks by the value head at ``value_path``). ForestError when
    the answer does not fit the request or nothing can be chosen."""
    results = list(response.results)
    if len(results) != plan.candidates:
        raise InvalidInputError(f'PredictPod: {len(results)} results for {plan.candidates} '
                                'candidates')
    per_bin, k = [], 0
    for intents in plan.intents:
        per_bin.append(results[k:k + len(intents)])
        k += len(intents)
    posts = [[convert.image_to_array(r.label_image, field='label_image',
                                     encodings=('mono16',)) for r in per] for per in per_bin]
    widths = [float(plan.msg.bins[b].bin_width_m) for b in plan.bins]
    conf = [[float(r.confidence) for r in per] for per in per_bin]
    values = pod_values(objective, plan.pre_labels, posts, widths,
                        [[r.dlo_m for r in per] for per in per_bin],
                        [[r.dlo_geometric_m for r in per] for per in per_bin],
                        value=PodValueInputs(value_head(value_path), plan.items, plan.intents,
                                             conf) if objective.dlo == 'value' else None)
    choice = choose_pod(plan.intents, values['learned'], conf,
                        dlo_geometric_m=values['geometric'], dlo_capacity_m=values['capacity'],
                        dlo_value_m=values.get('value'), objective=objective,
                        bin_names=[plan.bin_name(b) for b in plan.bins])
    chosen_bin = plan.bins[choice.bin]
    candidate_bin = [b for b, per in zip(plan.bins, plan.intents) for _ in per]
    msg = PlannerChoice(header=plan.msg.header, stow_id=plan.msg.stow_id, success=True,
                        chosen_index=choice.flat_index, chosen=results[choice.flat_index].intent,
                        candidates=[r.intent for r in results],
                        candidate_dlo_m=[v for per in values[objective.dlo] for v in per],
                        candidate_confidence=[c for per in conf for c in per],
                        reason=choice.reason, chosen_bin=chosen_bin,
                        bin_id=plan.msg.bins[chosen_bin].bin_id, candidate_bin=candidate_bin)
    record = {'stow_id': plan.msg.stow_id, 'pod_id': plan.msg.pod_id, 'success': True,
              'chosen_bin': chosen_bin, 'bin_id': msg.bin_id,
              'chosen_index': choice.flat_index, 'candidates': plan.candidates,
              'candidate_bin': candidate_bin, 'skipped': plan.skipped,
              **{f'dlo_{name}_m' if name != 'learned' else 'dlo_m':
                 [v for per in vals for v in per] for name, vals in values.items()},
              'confidence': [c for per in conf for c in per],
              'objective': objective.to_dict(), 'reason': choice.reason}
    return msg, record
