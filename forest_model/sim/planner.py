# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The simulated workcell planner: a direct insert where there is room, a sweep otherwise.

Sweep convention (bags/README.md): the plank enters at the sweep-box edge on the placement
box's side and travels to the opposite edge, pushing items away; the placement box lies at
the start side of the sweep box, in the space the plank clears.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from forest_model.sim.family import BASE
from forest_model.sim.protocol import CM, World
from forest_model.types import StowIntent, StowMode

__all__ = ['plan_intent', 'sweep_path']


def _norm_box(x0: float, y0: float, x1: float, y1: float) -> tuple[float, ...]:
    box = np.clip(np.array([x0, y0, x1, y1], dtype=np.float64), 0.0, 1.0).astype(np.float32)
    return tuple(float(v) for v in box)


def plan_intent(world: World, spec: Any, rng: np.random.Generator, cell: Any = BASE
                ) -> StowIntent:
    """Choose an intent as the cell's planner would, from the current free gaps.

    The cell's planner conventions (fields of every engine's cell): how often it sweeps
    although a gap fits (``p_sweep_anyway``), placement box width and sweep travel over the
    item's width (``box_factor``, ``sweep_factor``), and the plank's reach
    (``plank_depth``). ``spec`` needs ``width_m`` and ``height_m`` (its frontal extent).
    """
    W, H = world.W, world.H
    need = spec.width_m * CM + 1.0
    h = spec.height_m * CM
    top = 1.0 - min(1.0, (h + rng.uniform(1.0, 5.0)) / H)
    gaps = world.free_gaps()
    fits = [g for g in gaps if g[1] - g[0] >= need]
    if fits and rng.random() >= cell.p_sweep_anyway:
        widths = np.array([g[1] - g[0] for g in fits])
        g0, g1 = fits[int(rng.choice(len(fits), p=widths / widths.sum()))]
        bw = min(g1 - g0, need * rng.uniform(*cell.box_factor))
        x0 = g0 + rng.random() * max(0.0, g1 - g0 - bw)
        return StowIntent(StowMode.DIRECT_INSERT, _norm_box(x0 / W, top, (x0 + bw) / W, 1.0))
    # Sweep: enter at a wall or at the widest gap, push towards the side with more room.
    starts = [0.5, W - 0.5]
    if gaps:
        widest = max(gaps, key=lambda g: g[1] - g[0])
        starts.append(0.5 * (widest[0] + widest[1]))
    xs = float(starts[int(rng.integers(len(starts)))])
    free_right = sum(max(0.0, b - max(a, xs)) for a, b in gaps)
    free_left = sum(max(0.0, min(b, xs) - a) for a, b in gaps)
    direction = 1.0 if (xs < 1.0 or (xs < W - 1.0 and free_right >= free_left)) else -1.0
    dist = need * rng.uniform(*cell.sweep_factor) + 1.0
    xe = float(np.clip(xs + direction * dist, 0.0, W))
    pw = min(abs(xe - xs), need * rng.uniform(1.4, 2.3))
    plank_top = 1.0 - rng.uniform(*cell.plank_depth)
    px0, px1 = sorted((xs, xs + direction * pw))
    sx0, sx1 = sorted((xs, xe))
    return StowIntent(StowMode.SWEEP_INSERT, _norm_box(px0 / W, top, px1 / W, 1.0),
                      _norm_box(sx0 / W, plank_top, sx1 / W, 1.0))


def sweep_path(intent: StowIntent) -> tuple[float, float, float]:
    """The plank's path of a sweep intent, normalized: (x from, x to, top above the floor).

    It enters at the sweep-box edge on the placement box's side and travels to the
    opposite edge (the sweep convention above).
    """
    px1, _, px2, _ = intent.placement_box
    sx1, sy1, sx2, _ = intent.sweep_box
    rightward = 0.5 * (px1 + px2) <= 0.5 * (sx1 + sx2)
    xa, xb = (sx1, sx2) if rightward else (sx2, sx1)
    return xa, xb, 1.0 - sy1
