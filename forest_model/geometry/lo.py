# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Linear Opportunity (LO): the usable free width along the bin floor axis, in meters.

Definition (also in bags/README.md). An x-column of the bin opening is *occupied* when any
item occupies it at any height. The free columns form maximal gaps [a_k, b_k] between the
walls and the occupied spans; gaps narrower than ``min_gap_m`` (default 0.02 m) are unusable.

    LO = sum_k (b_k - a_k) * [b_k - a_k >= min_gap_m]          (meters)
    DLO = LO(post-stow) - LO(pre-stow)

``lo_from_state`` evaluates it exactly on the physics shapes (axis-aligned extents of every
item's collision shapes); ``lo_from_masks`` on a pixel grid, one column = bin_width_m / W.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

import numpy as np

from forest_model.errors import InvalidInputError

__all__ = ['MIN_GAP_M', 'lo_from_gaps', 'lo_from_masks', 'lo_from_state']

MIN_GAP_M = 0.02


class _HasGaps(Protocol):
    W: float

    def free_gaps(self) -> list[tuple[float, float]]: ...


def lo_from_gaps(gaps_m: Iterable[tuple[float, float]], *, min_gap_m: float = MIN_GAP_M
                 ) -> float:
    """LO of free gaps given as (start, end) meters."""
    widths = [b - a for a, b in gaps_m]
    return float(sum(w for w in widths if w >= min_gap_m - 1e-9))


def lo_from_state(world: _HasGaps, *, min_gap_m: float = MIN_GAP_M) -> float:
    """Exact LO of a sim.StowWorld (its free_gaps are in centimetres)."""
    return lo_from_gaps(((a / 100.0, b / 100.0) for a, b in world.free_gaps()),
                        min_gap_m=min_gap_m)


def lo_from_masks(masks: np.ndarray, bin_width_m: float, *, min_gap_m: float = MIN_GAP_M
                  ) -> float:
    """LO from instance masks: (N, H, W) bool stack or (H, W) label image (0 = background).

    The image must span the bin opening wall to wall (W columns = bin_width_m).
    """
    masks = np.asarray(masks)
    if masks.ndim == 3:
        occupied = masks.astype(bool).any(axis=(0, 1))  # (W,)
    elif masks.ndim == 2:
        occupied = (masks != 0).any(axis=0)  # (W,)
    else:
        raise InvalidInputError(f'masks: expected (N, H, W) or (H, W), got {masks.shape}')
    if not (np.isfinite(bin_width_m) and bin_width_m > 0):
        raise InvalidInputError(f'bin_width_m: must be positive, got {bin_width_m}')
    width = occupied.shape[0]
    if width == 0:
        return 0.0
    px = bin_width_m / width
    free = np.concatenate([[False], ~occupied, [False]]).astype(np.int8)
    edges = np.diff(free)
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return lo_from_gaps(((s * px, e * px) for s, e in zip(starts, ends)), min_gap_m=min_gap_m)
