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
    'ItemDimensions',
    'ItemProps',
    'NS_PER_S',
    'PROPERTY_NAMES',
    'StowBranch',
    'StowEvent',
    'StowIntent',
    'StowMode',
    'check_dimensions',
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


#: Catalogue dimensions beyond these are refused as absurd (a bag or message error, not an
#: item): an edge longer than MAX_EDGE_M, a weight above MAX_WEIGHT_KG.
MAX_EDGE_M = 3.0
MAX_WEIGHT_KG = 500.0


@dataclass(frozen=True)
class ItemDimensions:
    """Catalogue dimensions of an item (optional, noisy): the three edges of its bounding box
    in no particular order (m) and its weight (kg). NaN: not known (a catalogue gap)."""

    edges_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    weight_kg: float = math.nan

    @property
    def has_edges(self) -> bool:
        return all(math.isfinite(e) for e in self.edges_m)

    def as_message_fields(self) -> dict[str, float]:
        """length_m, width_m, height_m, weight_kg of ItemDimensions.msg (0: not known)."""
        def zero(v: float) -> float:
            return float(v) if math.isfinite(v) else 0.0
        return {'length_m': zero(self.edges_m[0]), 'width_m': zero(self.edges_m[1]),
                'height_m': zero(self.edges_m[2]), 'weight_kg': zero(self.weight_kg)}


def check_dimensions(length_m: float, width_m: float, height_m: float, weight_kg: float,
                     field: str = 'dimensions') -> ItemDimensions | None:
    """The ItemDimensions of ItemDimensions.msg's four numbers, where 0 means not known.

    :returns: None when nothing is known; edges only when all three are given.
    :raises InvalidInputError: naming the field: a non-finite, negative or absurd value
        (MAX_EDGE_M, MAX_WEIGHT_KG), or one or two edges of three.
    """
    values = {'length_m': length_m, 'width_m': width_m, 'height_m': height_m,
              'weight_kg': weight_kg}
    for name, value in values.items():
        v = float(value)
        if not math.isfinite(v) or v < 0:
            raise InvalidInputError(f'{field}.{name}: expected a size >= 0 (0: not known), got '
                                    f'{value}')
        limit = MAX_WEIGHT_KG if name == 'weight_kg' else MAX_EDGE_M
        if v > limit:
            raise InvalidInputError(f'{field}.{name}: {v:g} is not a plausible item size (at '
                                    f'most {limit:g})')
    edges = tuple(float(values[n]) for n in ('length_m', 'width_m', 'height_m'))
    known = sum(e > 0 for e in edges)
    if known not in (0, 3):
        raise InvalidInputError(f'{field}: {known} of 3 edges given (give all three or none)')
    weight = float(weight_kg) if float(weight_kg) > 0 else math.nan
    if not known and math.isnan(weight):
        return None
    return ItemDimensions(edges if known else (math.nan,) * 3, weight)  # type: ignore[arg-type]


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
    #: The induct station's side camera (optional): the face that will face the bin camera,
    #: at the induct camera's scale; None where the cell has none.
    induct_side_rgb: np.ndarray | None = None
    #: The item's catalogue dimensions (optional); None where the catalogue has none.
    dimensions: ItemDimensions | None = None

    @property
    def dlo_m(self) -> float:
        """Delta Linear Opportunity, meters."""
        return self.lo_after_m - self.lo_before_m
