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

__all__ = ['MIN_GAP_M', 'capacity_from_gaps', 'capacity_from_masks', 'capacity_from_state',
           'gaps_from_masks', 'lo_from_gaps', 'lo_from_masks', 'lo_from_state']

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


def capacity_from_gaps(gaps_m: Iterable[tuple[float, float]],
                       item_widths_m: tuple[float, float], *, margin_m: float = 0.01) -> float:
    """Capacity LO: each free gap's width weighted by the share of the items to come that
    fit into it (an item of width w fits a gap of at least w + margin_m).

        C = sum_k (b_k - a_k) * F(b_k - a_k - margin_m)

    F is the items' width distribution, taken log-uniform between the catalogue's smallest
    and largest width (``item_widths_m``): a gap no item fits counts 0, one every item fits
    its whole width. Leaving a sliver beside an item costs what the sliver is worth to the
    items still to come; filling a tight gap costs little.
    """
    low, high = (float(v) for v in item_widths_m)
    if not (np.isfinite(low) and np.isfinite(high) and 0 < low < high):
        raise InvalidInputError(f'item_widths_m: expected 0 < smallest < largest, got '
                                f'{item_widths_m}')
    gaps = np.array([b - a for a, b in gaps_m], dtype=np.float64)
    if gaps.size == 0:
        return 0.0
    room = np.maximum(gaps - margin_m, 1e-9)
    share = np.clip(np.log(room / low) / np.log(high / low), 0.0, 1.0)
    return float(np.sum(gaps * share))


def capacity_from_state(world: _HasGaps, item_widths_m: tuple[float, float]) -> float:
    """Capacity LO of a simulator world (its free_gaps are in centimetres)."""
    return capacity_from_gaps([(a / 100.0, b / 100.0) for a, b in world.free_gaps()],
                              item_widths_m)


def capacity_from_masks(masks: np.ndarray, bin_width_m: float,
                        item_widths_m: tuple[float, float]) -> float:
    """Capacity LO of instance masks (as lo_from_masks takes them)."""
    return capacity_from_gaps(gaps_from_masks(masks, bin_width_m), item_widths_m)


def gaps_from_masks(masks: np.ndarray, bin_width_m: float) -> list[tuple[float, float]]:
    """The free gaps (start, end) in meters of instance masks (as lo_from_masks takes them)."""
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
        return []
    px = bin_width_m / width
    free = np.concatenate([[False], ~occupied, [False]]).astype(np.int8)
    edges = np.diff(free)
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(s * px, e * px) for s, e in zip(starts, ends)]


def lo_from_masks(masks: np.ndarray, bin_width_m: float, *, min_gap_m: float = MIN_GAP_M
                  ) -> float:
    """LO from instance masks: (N, H, W) bool stack or (H, W) label image (0 = background).

    The image must span the bin opening wall to wall (W columns = bin_width_m).
    """
    return lo_from_gaps(gaps_from_masks(masks, bin_width_m), min_gap_m=min_gap_m)

