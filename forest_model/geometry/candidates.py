# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The planner's candidate intents of one stow, laid out on the masks a camera gives: direct
inserts where the item fits a free gap, sweeps that make room. planner_node, the closed loop,
the pod protocol and branched generation (``forest sim --branches``) all propose with it."""

from __future__ import annotations

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.types import StowIntent, StowMode

__all__ = ['free_gaps', 'propose_candidates']


def free_gaps(occupied_columns: np.ndarray) -> list[tuple[float, float]]:
    """Free intervals [a, b) in normalized x of a (R,) bool column-occupancy vector."""
    r = occupied_columns.shape[0]
    gaps, start = [], None
    for i, occ in enumerate(list(occupied_columns) + [True]):
        if not occ and start is None:
            start = i
        elif occ and start is not None:
            gaps.append((start / r, i / r))
            start = None
    return gaps


def _box(x0, y0, x1, y1) -> tuple[float, float, float, float]:
    x0, x1 = sorted((float(np.clip(x0, 0, 1)), float(np.clip(x1, 0, 1))))
    if x1 - x0 < 1e-3:
        x1 = min(1.0, x0 + 1e-3)
        x0 = x1 - 1e-3
    return (x0, float(np.clip(y0, 0, 0.999)), x1, float(np.clip(y1, 0.001, 1)))


def propose_candidates(pre_slots: np.ndarray, item: np.ndarray, *, positions: int = 5,
                       sweeps: int = 3) -> list[StowIntent]:
    """Candidate intents for one stow.

    :param pre_slots: (S, R, R) bool pre-stow slots (slot 0 empty).
    :param item: (R, R) bool canonical new-item mask at the bin's model pixel scale.
    :returns: up to ``positions`` direct inserts (only where the item fits) and ``sweeps``
        sweep inserts; never empty (falls back to sweeps when nothing fits).
    """
    if pre_slots.ndim != 3 or item.shape != pre_slots.shape[1:]:
        raise InvalidInputError(f'pre_slots {pre_slots.shape} / item {item.shape}: '
                                'expected (S, R, R) and (R, R)')
    r = item.shape[0]
    if not item.any():
        raise InvalidInputError('item: empty mask')
    cols, rows = np.nonzero(item.any(axis=0))[0], np.nonzero(item.any(axis=1))[0]
    w = (cols.max() - cols.min() + 1) / r
    h = (rows.max() - rows.min() + 1) / r
    top = 1.0 - min(1.0, h + 0.05)
    need = w + 1.0 / r
    gaps = free_gaps(pre_slots.any(axis=(0, 1)))
    out: list[StowIntent] = []
    fits = sorted((g for g in gaps if g[1] - g[0] >= need), key=lambda g: g[0] - g[1])
    slots_per_gap = []
    for g0, g1 in fits:   # left-aligned, right-aligned, centred: in that order per gap
        bw = min(g1 - g0, need * 1.3)
        slots_per_gap.append([(g0, g0 + bw), (g1 - bw, g1),
                              (0.5 * (g0 + g1) - bw / 2, 0.5 * (g0 + g1) + bw / 2)])
    for k in range(3):
        for per_gap in slots_per_gap:
            if len(out) < positions:
                x0, x1 = per_gap[k]
                out.append(StowIntent(StowMode.DIRECT_INSERT, _box(x0, top, x1, 1.0)))
    n_sweeps = sweeps if out else max(sweeps, 1)
    starts = [0.5 / r, 1.0 - 0.5 / r]
    if gaps:
        widest = max(gaps, key=lambda g: g[1] - g[0])
        starts.insert(1, 0.5 * (widest[0] + widest[1]))
    for xs in starts[:n_sweeps]:
        free_right = sum(max(0.0, b - max(a, xs)) for a, b in gaps)
        free_left = sum(max(0.0, min(b, xs) - a) for a, b in gaps)
        direction = 1.0 if (xs < 0.02 or (xs < 0.98 and free_right >= free_left)) else -1.0
        xe = float(np.clip(xs + direction * (need * 1.2 + 0.02), 0.0, 1.0))
        pw = min(abs(xe - xs), need * 1.15)
        out.append(StowIntent(StowMode.SWEEP_INSERT,
                              _box(xs, top, xs + direction * pw, 1.0),
                              _box(xs, 0.3, xe, 1.0)))
    return out
