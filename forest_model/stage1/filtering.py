# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Event filtering: input sanity, N_post == N_pre + 1, and an automatic consistency check.

The consistency check replaces the paper's VLM audit (appendix C): a matched pair must not
jump across the bin or change its visible area wildly, and the new item must appear near
the placement or the sweep box.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.stage1.matching import box_centres
from forest_model.types import StowIntent

__all__ = [
    'MAX_INSTANCES',
    'FilterConfig',
    'RejectReason',
    'Rejection',
    'RejectionCounter',
    'box_gap',
    'check_consistency',
    'check_count',
    'check_instance_count',
    'check_masks',
    'check_image_pair',
    'coerce_intent',
]


class RejectReason(Enum):
    """Why a stow event was dropped from the supervision."""

    NO_POST_IMAGE = 'no_post_image'
    SIZE_MISMATCH = 'size_mismatch'
    BAD_INTENT = 'bad_intent'
    EMPTY_MASK = 'empty_mask'
    COUNT_MISMATCH = 'count_mismatch'
    LARGE_DISPLACEMENT = 'large_displacement'
    AREA_CHANGE = 'area_change'
    NEW_ITEM_OFF_INTENT = 'new_item_off_intent'
    BAD_INDUCT = 'bad_induct'
    TOO_MANY_INSTANCES = 'too_many_instances'


#: Most instances one label map may hold. Stage 1 builds every instance's mask at full image
#: resolution (N x H x W bytes), so a label map that is no bin's (a depth image on the mask
#: topic, noise) would take gigabytes; and a world model takes at most 64 slots
#: (WorldConfig.max_slots), so no such stow could be trained on.
MAX_INSTANCES = 64


@dataclass(frozen=True)
class Rejection:
    """A dropped event: the reason and a human-readable detail naming the value."""

    reason: RejectReason
    detail: str
    stow_id: str = ''


@dataclass(frozen=True)
class FilterConfig:
    """Thresholds of the consistency check, per mode (direct insert, sweep insert).

    Distances are normalized bin units; the defaults sit above the largest value of a true
    match on the simulator's training seeds (bench/bench_matching.py --audit).
    """

    #: Largest centre displacement of a matched pre/post pair (sweeps push items far).
    max_displacement: tuple[float, float] = (0.45, 1.1)
    #: Visible-area ratio post/pre of a matched pair must lie in [1/max, max].
    max_area_ratio: tuple[float, float] = (2.0, 8.0)
    #: Largest gap between the new item's box and the nearer intent box.
    max_new_item_gap: float = 0.45
    #: Smallest instance at full resolution, pixels.
    min_area_px: int = 4

    def __post_init__(self):
        for name in ('max_displacement', 'max_area_ratio'):
            value = tuple(float(v) for v in getattr(self, name))
            object.__setattr__(self, name, value)
            if len(value) != 2:
                raise ConfigError(f'FilterConfig.{name}: expected (direct, sweep), got {value}')
        if not (min(self.max_displacement) > 0 and min(self.max_area_ratio) >= 1
                and self.max_new_item_gap >= 0 and self.min_area_px >= 1):
            raise ConfigError(f'FilterConfig: out of range: {self}')


class RejectionCounter(Counter):
    """Counts of rejections by RejectReason value (a Counter of str)."""

    def add(self, rejection: Rejection) -> None:
        self[rejection.reason.value] += 1

    def summary(self) -> dict[str, int]:
        return {r.value: int(self.get(r.value, 0)) for r in RejectReason}


def coerce_intent(intent: StowIntent | Sequence[float]) -> StowIntent | Rejection:
    """A StowIntent from a StowIntent or its 9-vector; BAD_INTENT for NaN or invalid boxes."""
    try:
        if isinstance(intent, StowIntent):
            vec = intent.as_vector()
        else:
            vec = np.asarray(intent, dtype=np.float64).reshape(-1)
            if vec.shape != (9,):
                return Rejection(RejectReason.BAD_INTENT, f'intent: expected 9 values, '
                                 f'got {vec.shape[0]}')
        if not np.all(np.isfinite(vec)):
            return Rejection(RejectReason.BAD_INTENT, f'intent: non-finite box in {vec.tolist()}')
        return intent if isinstance(intent, StowIntent) else StowIntent.from_vector(vec)
    except (InvalidInputError, ValueError) as exc:
        return Rejection(RejectReason.BAD_INTENT, f'intent: {exc}')


def check_image_pair(rgb: np.ndarray | None, labels: np.ndarray, field: str
                     ) -> Rejection | None:
    """SIZE_MISMATCH unless rgb is (H, W, 3) and labels is (H, W); NO_POST_IMAGE if rgb None."""
    if rgb is None:
        return Rejection(RejectReason.NO_POST_IMAGE, f'{field}: image missing')
    rgb_shape, lab_shape = np.shape(rgb), np.shape(labels)
    if len(rgb_shape) != 3 or rgb_shape[2] != 3 or lab_shape != rgb_shape[:2]:
        return Rejection(RejectReason.SIZE_MISMATCH,
                         f'{field}: labels {lab_shape} do not match image {rgb_shape}')
    return None


def check_instance_count(n: int, field: str) -> Rejection | None:
    """TOO_MANY_INSTANCES when a label map holds more than MAX_INSTANCES instances."""
    if n > MAX_INSTANCES:
        return Rejection(RejectReason.TOO_MANY_INSTANCES,
                         f'{field}: {n} instances, more than {MAX_INSTANCES} (not a label map '
                         f'of a bin?)')
    return None


def check_count(n_pre: int, n_post: int) -> Rejection | None:
    """COUNT_MISMATCH unless N_post == N_pre + 1."""
    if n_post != n_pre + 1:
        return Rejection(RejectReason.COUNT_MISMATCH,
                         f'N_post={n_post} != N_pre + 1 = {n_pre + 1}')
    return None


def check_masks(masks: np.ndarray, field: str, config: FilterConfig,
                allow_none: bool) -> Rejection | None:
    """EMPTY_MASK when an instance is below min_area_px or (unless allowed) there is none."""
    if masks.shape[0] == 0:
        if allow_none:
            return None
        return Rejection(RejectReason.EMPTY_MASK, f'{field}: no instances')
    areas = np.count_nonzero(masks, axis=(1, 2))
    small = int(np.argmin(areas))
    if areas[small] < config.min_area_px:
        return Rejection(RejectReason.EMPTY_MASK, f'{field}: instance {small} has '
                         f'{int(areas[small])} px < {config.min_area_px}')
    return None


def box_gap(box: np.ndarray, other: np.ndarray) -> float:
    """Euclidean gap between two [x1, y1, x2, y2] boxes (0 when they overlap)."""
    dx = max(0.0, float(other[0] - box[2]), float(box[0] - other[2]))
    dy = max(0.0, float(other[1] - box[3]), float(box[1] - other[3]))
    return float(np.hypot(dx, dy))


def check_consistency(pre_boxes: np.ndarray, post_boxes: np.ndarray, pre_area: np.ndarray,
                      post_area: np.ndarray, post_of_pre: np.ndarray, new_post: int,
                      intent: StowIntent, config: FilterConfig) -> Rejection | None:
    """The automatic audit of one matching (boxes normalized, areas in any common unit)."""
    matched = post_boxes[post_of_pre]  # (N_pre, 4)
    mode = int(intent.mode)
    max_shift, max_ratio = config.max_displacement[mode], config.max_area_ratio[mode]
    if pre_boxes.shape[0]:
        shift = np.linalg.norm(box_centres(matched) - box_centres(pre_boxes), axis=1)
        worst = int(np.argmax(shift))
        if shift[worst] > max_shift:
            return Rejection(RejectReason.LARGE_DISPLACEMENT,
                             f'pre item {worst} moved {shift[worst]:.3f} > {max_shift}')
        ratio = post_area[post_of_pre] / np.maximum(pre_area, 1e-12)
        log_ratio = np.abs(np.log(np.maximum(ratio, 1e-12)))
        worst = int(np.argmax(log_ratio))
        if log_ratio[worst] > np.log(max_ratio):
            return Rejection(RejectReason.AREA_CHANGE,
                             f'pre item {worst} visible area x{ratio[worst]:.2f} outside '
                             f'[1/{max_ratio}, {max_ratio}]')
    targets = [intent.placement_box] + ([intent.sweep_box] if intent.sweep_box else [])
    gap = min(box_gap(post_boxes[new_post], np.asarray(t)) for t in targets)
    if gap > config.max_new_item_gap:
        return Rejection(RejectReason.NEW_ITEM_OFF_INTENT,
                         f'new item {gap:.3f} from the intent boxes > {config.max_new_item_gap}')
    return None
