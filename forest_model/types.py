# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Core records shared by every stage: stow intent, item properties, the stow event."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum
import math
from typing import Any

import numpy as np

from forest_model.errors import InvalidInputError

__all__ = [
    'Box',
    'GroundTruth',
    'ItemProps',
    'NS_PER_S',
    'PROPERTY_NAMES',
    'StowBranch',
    'StowEvent',
    'StowIntent',
    'StowMode',
    'ns_to_sec_nanosec',
    'stamp_to_ns',
    'validate_box',
]

NS_PER_S = 1_000_000_000

#: x1, y1, x2, y2 in normalized bin coordinates (x right from the left wall, y down from the
#: top of the bin opening), all in [0, 1].
Box = tuple[float, float, float, float]

#: The six ARMBench item attributes, in the order of ItemProps and of the multi-hot vector.
PROPERTY_NAMES = ('rigid', 'round', 'square', 'conveyable', 'foldable', 'fragile')


class StowMode(IntEnum):
    """How the stow is executed (values equal forest_interfaces/StowIntent MODE_*)."""

    DIRECT_INSERT = 0
    SWEEP_INSERT = 1


def stamp_to_ns(stamp: Any) -> int:
    """A builtin_interfaces/Time (rclpy's or a rosbags typestore's: anything with ``sec`` and
    ``nanosec``) -> integer nanoseconds, the key of a stow event's parts."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_sec_nanosec(ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec) of a builtin_interfaces/Time."""
    return int(ns // NS_PER_S), int(ns % NS_PER_S)


def validate_box(box: Sequence[float], name: str) -> Box:
    """Return box as a tuple of 4 floats or raise InvalidInputError naming the field."""
    try:
        values = tuple(float(v) for v in box)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f'{name}: expected 4 numbers, got {box!r}') from exc
    if len(values) != 4:
        raise InvalidInputError(f'{name}: expected 4 numbers x1,y1,x2,y2, got {len(values)}')
    if not all(math.isfinite(v) for v in values):
        raise InvalidInputError(f'{name}: non-finite value in {values}')
    x1, y1, x2, y2 = values
    if not all(-1e-6 <= v <= 1 + 1e-6 for v in values):
        raise InvalidInputError(f'{name}: values must lie in [0, 1], got {values}')
    if not (x1 < x2 and y1 < y2):
        raise InvalidInputError(f'{name}: need x1 < x2 and y1 < y2, got {values}')
    return values  # type: ignore[return-value]


@dataclass(frozen=True)
class ItemProps:
    """The six ARMBench attributes of an item."""

    rigid: bool = True
    round: bool = False
    square: bool = False
    conveyable: bool = True
    foldable: bool = False
    fragile: bool = False

    def as_array(self) -> np.ndarray:
        """Return the 6-bit multi-hot vector (float32), in PROPERTY_NAMES order."""
        return np.array([getattr(self, n) for n in PROPERTY_NAMES], dtype=np.float32)

    @classmethod
    def from_array(cls, bits: Sequence[Any]) -> ItemProps:
        """Build from a 6-element sequence of truthy values."""
        bits = list(bits)
        if len(bits) != 6:
            raise InvalidInputError(f'item properties: expected 6 values, got {len(bits)}')
        return cls(**{n: bool(b) for n, b in zip(PROPERTY_NAMES, bits)})


@dataclass(frozen=True)
class StowIntent:
    """A planned stow: mode, placement box and (for sweeps) the sweep box."""

    mode: StowMode
    placement_box: Box
    sweep_box: Box | None = None

    def __post_init__(self):
        object.__setattr__(self, 'mode', StowMode(int(self.mode)))
        object.__setattr__(self, 'placement_box',
                           validate_box(self.placement_box, 'placement_box'))
        if self.mode == StowMode.SWEEP_INSERT:
            if self.sweep_box is None:
                raise InvalidInputError('sweep_box: required for mode SWEEP_INSERT')
            object.__setattr__(self, 'sweep_box', validate_box(self.sweep_box, 'sweep_box'))
        elif self.sweep_box is not None:
            object.__setattr__(self, 'sweep_box', None)

    def as_vector(self) -> np.ndarray:
        """Return [mode, place x1,y1,x2,y2, sweep x1,y1,x2,y2] as float32 (zeros: no sweep)."""
        sweep = self.sweep_box if self.sweep_box is not None else (0.0, 0.0, 0.0, 0.0)
        return np.array([float(self.mode), *self.placement_box, *sweep], dtype=np.float32)

    @classmethod
    def from_vector(cls, vec: Sequence[float]) -> StowIntent:
        """Inverse of as_vector."""
        vec = [float(v) for v in vec]
        mode = StowMode(int(round(vec[0])))
        sweep = tuple(vec[5:9]) if mode == StowMode.SWEEP_INSERT else None
        return cls(mode, tuple(vec[1:5]), sweep)


@dataclass(frozen=True)
class GroundTruth:
    """Simulator ground truth of identities; measurement code only, never a model input.

    post_label_of_pre[i] is the post-stow label of the item with pre-stow label i + 1 (0 when
    not visible after the stow).
    """

    post_label_of_pre: np.ndarray
    new_item_post_label: int


@dataclass(frozen=True)
class StowBranch:
    """Where a branched stow stands among the alternatives of its pre-stow state
    (``forest sim --branches``: several intents executed from one saved state).

    Measurement data: what the simulator did, never a model input.
    """

    #: Shared by the branches of one pre-stow state (the executed branch's stow id).
    group_id: str
    #: 0: the branch the bin's chain continued from; 1..count-1: counterfactual branches.
    index: int
    count: int
    #: The same intent executed again from the same state with independent noise: what an
    #: oracle that executes a candidate would have seen (the ceiling of any ranking).
    repeat_success: bool
    repeat_lo_after_m: float

    @property
    def executed(self) -> bool:
        """True for the branch the chain continued from (an ordinary stow)."""
        return self.index == 0


@dataclass
class StowEvent:
    """One stow as recorded: images, label maps, intent, item, outcome.

    Images are HxWx3 uint8 RGB; label maps are HxW uint16 (0 = background, i = item i) with
    ids assigned independently in each image, as a segmenter would.
    """

    stow_id: str
    bin_id: str
    stamp_ns: int
    intent: StowIntent
    props: ItemProps
    bin_width_m: float
    bin_height_m: float
    pre_rgb: np.ndarray
    post_rgb: np.ndarray | None
    induct_rgb: np.ndarray
    pre_labels: np.ndarray | None = None
    post_labels: np.ndarray | None = None
    success: bool = True
    lo_before_m: float = float('nan')
    lo_after_m: float = float('nan')
    ground_truth: GroundTruth | None = None
    extras: dict = field(default_factory=dict)
    #: None for an ordinary stow; set on every branch of a branched bag.
    branch: StowBranch | None = None

    @property
    def dlo_m(self) -> float:
        """Delta Linear Opportunity, meters."""
        return self.lo_after_m - self.lo_before_m
