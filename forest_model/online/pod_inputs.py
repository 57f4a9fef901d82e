# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The inputs of a pod decision, without ROS: a bin's candidates as the planner proposes
them, the checks of a pod request, its candidates grouped by bin for one batched
``ForesightEngine.predict_pod`` call and put back in request order, and the values the
choice ranks by.

planner_node's single-bin and pod modes both propose a bin's candidates with
``propose_for_bin``; foresight_node's PredictPod handler checks and groups with the rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.online.pod_value import PodValueHead, candidate_features
from forest_model.planning import PLAN_GRID, Objective, plan_inputs
from forest_model.types import ItemDimensions, StowIntent

__all__ = ['MAX_POD_BINS', 'PLAN_GRID', 'PodGroups', 'PodValueInputs', 'bin_candidates',
           'check_bin_size', 'check_pod_query', 'group_by_bin', 'pod_features', 'pod_values',
           'propose_for_bin']

#: Most bins one PredictPod request (and one PodStow) may hold.
MAX_POD_BINS = 32
#: A bin's width and height in meters lie in this open range (as ForesightEngine.prepare's).
_BIN_SIZE_M = (0.01, 10.0)


def check_bin_size(width_m: float, height_m: float, *, field: str = '') -> None:
    """InvalidInputError naming the field when a bin size is not finite or out of range."""
    low, high = _BIN_SIZE_M
    for name, value in (('bin_width_m', width_m), ('bin_height_m', height_m)):
        if not (math.isfinite(value) and low < value < high):
            raise InvalidInputError(f'{field}{name}: expected meters in ({low:g}, {high:g}), '
                                    f'got {value}')


def propose_for_bin(pre_rgb: np.ndarray, pre_labels: np.ndarray, induct_rgb: np.ndarray, *,
                    induct_px_per_m: float, threshold: float, bin_width_m: float,
                    bin_height_m: float, positions: int, sweeps: int,
                    resolution: int = PLAN_GRID, side_rgb: np.ndarray | None = None,
                    dimensions: ItemDimensions | None = None) -> list[StowIntent]:
    """The planner's candidate intents in one bin (``planning.plan_inputs``) from what its
    camera and the induct station see, the bin's size checked first; InvalidInputError (a
    ForestError) when it cannot."""
    return bin_candidates(pre_rgb, pre_labels, induct_rgb, induct_px_per_m=induct_px_per_m,
                          threshold=threshold, bin_width_m=bin_width_m,
                          bin_height_m=bin_height_m, positions=positions, sweeps=sweeps,
                          resolution=resolution, side_rgb=side_rgb, dimensions=dimensions)[0]


def bin_candidates(pre_rgb: np.ndarray, pre_labels: np.ndarray, induct_rgb: np.ndarray, *,
                   induct_px_per_m: float, threshold: float, bin_width_m: float,
                   bin_height_m: float, positions: int, sweeps: int,
                   resolution: int = PLAN_GRID, side_rgb: np.ndarray | None = None,
                   dimensions: ItemDimensions | None = None
                   ) -> tuple[list[StowIntent], np.ndarray]:
    """As propose_for_bin, with the canonical item on the planner's grid it proposed for
    ((R, R) bool, R columns = the bin width; the value head's input)."""
    check_bin_size(bin_width_m, bin_height_m)
    got = plan_inputs(pre_rgb, pre_labels, induct_rgb, induct_px_per_m=induct_px_per_m,
                      threshold=threshold, bin_width_m=bin_width_m, bin_height_m=bin_height_m,
                      positions=positions, sweeps=sweeps, resolution=resolution,
                      side_rgb=side_rgb, dimensions=dimensions)
    return got.candidates, got.item


def check_pod_query(pre_rgb: np.ndarray, pre_labels: np.ndarray, width_m: float,
                    height_m: float, *, field: str) -> None:
    """The checks of one decoded bin of a pod request: its size, and the label image at the
    image's size (InvalidInputError naming the field, e.g. 'bins[2].')."""
    check_bin_size(width_m, height_m, field=field)
    if pre_labels.shape != pre_rgb.shape[:2]:
        raise InvalidInputError(f'{field}pre_masks: size {pre_labels.shape[::-1]} differs from '
                                f'pre_image {pre_rgb.shape[1::-1]}')


@dataclass(frozen=True)
class PodGroups:
    """A pod request's candidates grouped by bin: ``bins[g]`` is the request's bin of group
    g, ``intents[g]`` its candidates and ``positions[g]`` their indices in the request."""

    bins: list[int]
    intents: list[list[StowIntent]]
    positions: list[list[int]]

    def in_request_order(self, results: Sequence[Sequence]) -> list:
        """Per-group results (as predict_pod returns them) -> one list in request order."""
        out: list = [None] * sum(len(p) for p in self.positions)
        for group, where in zip(results, self.positions):
            if len(group) != len(where):
                raise InvalidInputError(f'pod results: {len(group)} for {len(where)} '
                                        'candidates of a bin')
            for result, k in zip(group, where):
                out[k] = result
        return out


def group_by_bin(intents: Sequence[StowIntent], candidate_bin: Sequence[int], n_bins: int, *,
                 max_candidates: int, max_bins: int = MAX_POD_BINS) -> PodGroups:
    """Check a pod request's sizes and group its candidates by bin (bins in index order, a bin
    no candidate names left out); InvalidInputError naming what is wrong."""
    if not 1 <= n_bins <= max_bins:
        raise InvalidInputError(f'bins: {n_bins}, expected 1 to {max_bins}')
    if not 1 <= len(intents) <= max_candidates:
        raise InvalidInputError(f'candidates: {len(intents)}, expected 1 to '
                                f'{max_candidates} (max_pod_candidates)')
    if len(candidate_bin) != len(intents):
        raise InvalidInputError(f'candidate_bin: {len(candidate_bin)} entries for '
                                f'{len(intents)} candidates')
    by_bin: dict[int, list[int]] = {}
    for k, b in enumerate(candidate_bin):
        if not 0 <= int(b) < n_bins:
            raise InvalidInputError(f'candidate_bin[{k}]: {int(b)}, expected 0 to {n_bins - 1}')
        by_bin.setdefault(int(b), []).append(k)
    bins = sorted(by_bin)
    return PodGroups(bins, [[intents[k] for k in by_bin[b]] for b in bins],
                     [by_bin[b] for b in bins])


def pod_values(objective: Objective, pre_labels: Sequence[np.ndarray],
               post_labels: Sequence[Sequence[np.ndarray]], bin_widths_m: Sequence[float],
               dlo_m: Sequence[Sequence[float]], dlo_geometric_m: Sequence[Sequence[float]],
               *, value: PodValueInputs | None = None) -> dict[str, list[list[float]]]:
    """Per DLO source ('learned', 'geometric', 'capacity', and 'value' with ``value``), per
    bin, per candidate: the values ``planning.choose_pod`` ranks by. The capacity DLO is
    ``objective.capacity_dlo`` of each bin's pre-stow label image and its candidates'
    predicted label images; the value is the value head's on ``pod_features``."""
    capacity = [objective.capacity_dlo(pre, posts, width)
                for pre, posts, width in zip(pre_labels, post_labels, bin_widths_m)]
    out = {'learned': [[float(v) for v in per] for per in dlo_m],
           'geometric': [[float(v) for v in per] for per in dlo_geometric_m],
           'capacity': [[float(v) for v in per] for per in capacity]}
    if value is not None:
        features = pod_features(objective, pre_labels, value.items, bin_widths_m,
                                value.intents, out, value.confidence, post_labels)
        out['value'] = [[float(v) for v in value.head.value(f)] for f in features]
    return out


@dataclass(frozen=True)
class PodValueInputs:
    """What the value head needs beside the values: the value head, per bin the item on the
    planner's grid, the candidates and their confidences."""

    head: PodValueHead
    items: Sequence[np.ndarray]
    intents: Sequence[Sequence[StowIntent]]
    confidence: Sequence[Sequence[float]]


def pod_features(objective: Objective, pre_labels: Sequence[np.ndarray],
                 items: Sequence[np.ndarray], bin_widths_m: Sequence[float],
                 intents: Sequence[Sequence[StowIntent]], values: dict[str, list[list[float]]],
                 confidence: Sequence[Sequence[float]],
                 post_labels: Sequence[Sequence[np.ndarray]]) -> list[np.ndarray]:
    """Per bin the (K, F) features of its candidates (online.pod_value.candidate_features)."""
    return [candidate_features(pre, item, width, per, values['capacity'][b],
                               values['geometric'][b], values['learned'][b], confidence[b],
                               objective.item_widths_m, post_labels[b])
            for b, (pre, item, width, per) in enumerate(zip(pre_labels, items, bin_widths_m,
                                                              intents))]
