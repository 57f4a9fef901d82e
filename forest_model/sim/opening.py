# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What every engine computes the same way along the bin opening (x in centimetres): the
occupied and free intervals, bookshelf packing, where a worker sets a pre-filled item, and
the random numbering of visible instances in a rendered label map."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ['fill_x', 'free_gaps', 'merge_spans', 'number_labels', 'packed_x', 'release_x']

_MIN_VISIBLE_PX = 6


def merge_spans(extents: Iterable[tuple[float, float]], width: float
                ) -> list[tuple[float, float]]:
    """Merged x-intervals of items' (x0, x1) extents, clipped to [0, width]."""
    spans = []
    for x0, x1 in extents:
        x0, x1 = max(0.0, x0), min(width, x1)
        if x1 > x0:
            spans.append((x0, x1))
    spans.sort()
    merged: list[list[float]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def free_gaps(occupied: list[tuple[float, float]], width: float) -> list[tuple[float, float]]:
    """The free x-intervals between merged occupied ones and the walls at 0 and width."""
    gaps, x = [], 0.0
    for a, b in occupied:
        if a > x:
            gaps.append((x, a))
        x = max(x, b)
    if x < width:
        gaps.append((x, width))
    return gaps


def packed_x(occupied: list[tuple[float, float]], width: float, x1: float, x2: float,
             w: float) -> float:
    """Centre x of an item of width w packed inside [x1, x2] towards the nearest obstacle
    (an item's side or a wall) as seen from the box centre (bookshelf packing)."""
    centre = 0.5 * (x1 + x2)
    left = max([0.0] + [b for a, b in occupied if b <= centre])
    right = min([width] + [a for a, b in occupied if a >= centre])
    lo, hi = x1 + w / 2, x2 - w / 2
    if hi < lo:                       # box narrower than the item: centre it
        return centre
    if centre - left <= right - centre:
        return float(np.clip(left + w / 2 + 0.3, lo, hi))
    return float(np.clip(right - w / 2 - 0.3, lo, hi))


def release_x(occupied: list[tuple[float, float]], width: float, x1: float, x2: float,
              w: float, sigma: float, rng: np.random.Generator) -> float:
    """The robot's release x (cm) of an item of width w into the placement box [x1, x2]:
    packed (packed_x), with an error of ``sigma`` times the box's free width, inside the
    walls."""
    cx = packed_x(occupied, width, x1, x2, w)
    box_w = x2 - x1
    cx += rng.normal(0.0, sigma * max(box_w - w, 0.5 * w))
    return float(np.clip(cx, w / 2 + 0.2, width - w / 2 - 0.2)) if w < width else width / 2


def fill_x(gaps: list[tuple[float, float]], w: float, rng: np.random.Generator
           ) -> float | None:
    """Where a worker sets a pre-filled item of width w (cm): in a free gap that fits,
    against its left or right end most of the time; None when no gap fits."""
    fits = [g for g in gaps if g[1] - g[0] >= w]
    if not fits:
        return None
    g0, g1 = fits[int(rng.integers(len(fits)))]
    side = rng.random()
    return (g0 + w / 2 if side < 0.35 else g1 - w / 2 if side < 0.7
            else rng.uniform(g0 + w / 2, g1 - w / 2))


def number_labels(owner: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, dict[int, int]]:
    """Label map (uint16) from an item-uid image: the items with at least 6 visible pixels,
    numbered 1..N in random order as a segmenter would; and uid -> label."""
    counts = np.bincount(owner.ravel(), minlength=1)  # pixels per uid; index 0 = background
    visible = [u for u in range(1, len(counts)) if counts[u] >= _MIN_VISIBLE_PX]
    order = rng.permutation(len(visible))
    label_of = {visible[i]: int(k + 1) for k, i in enumerate(order)}
    lut = np.zeros(len(counts), np.uint16)
    for u, lab in label_of.items():
        lut[u] = lab
    return np.take(lut, owner), label_of
