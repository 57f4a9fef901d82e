# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Hand-built slot-aligned Samples for the evaluation tests (rectangles standing on the floor)."""

from __future__ import annotations

import numpy as np

from forest_model.geometry import lo_from_masks
from forest_model.stage1.canonical import canonicalize_item
from forest_model.stage1.sample import Sample


def _rect(r: int, x0: int, w: int, h: int, lift: int = 0) -> np.ndarray:
    m = np.zeros((r, r), dtype=bool)
    m[r - h - lift:r - lift, x0:x0 + w] = True
    return m


def make_chain(rng: np.random.Generator, *, r: int = 32, length: int = 1, n0: int = 1,
               bin_id: str = 'bin', mode: int = 0, width_m: float = 0.4) -> list[Sample]:
    """A chain of direct/sweep stows into one bin: each stow adds one rectangle on the floor.

    The post state's new item sits where the placement box says, shifted by a random offset,
    so copy-paste + gravity is imperfect but informative.
    """
    items = []  # (x0, w, h) of items in the bin
    x = 1
    for _ in range(n0):
        w, h = int(rng.integers(3, 6)), int(rng.integers(4, r // 2))
        items.append((x, w, h))
        x += w + int(rng.integers(1, 3))
    rgb = (rng.integers(40, 80, size=(r, r, 3))).astype(np.uint8)
    out, prev = [], ''
    for step in range(length):
        w, h = int(rng.integers(3, 6)), int(rng.integers(4, r // 2))
        x0 = min(x + int(rng.integers(0, 3)), r - w - 1)
        x += w + 1
        pre_masks = [_rect(r, *it) for it in items]
        new = _rect(r, x0, w, h)
        order = rng.permutation(len(items))  # stage 1 orders slots per event
        pre_slots = np.zeros((len(items) + 1, r, r), dtype=bool)
        post_slots = np.zeros_like(pre_slots)
        post_slots[0] = new
        for k, j in enumerate(order):
            pre_slots[k + 1] = post_slots[k + 1] = pre_masks[j]
        jitter = rng.normal(0, 1.5, size=2) / r
        cx, cy = (x0 + w / 2) / r + jitter[0], (r - h / 2) / r - 0.25
        box = np.clip([cx - w / r / 2, cy - h / r / 2, cx + w / r / 2, cy + h / r / 2], 0, 1)
        sweep = [0.0, 0.1, 0.5, 0.9] if mode else [0.0] * 4
        induct = np.zeros((r, r, 3), dtype=np.uint8)
        canon = canonicalize_item(new)
        induct[canon] = rng.integers(150, 255, size=3).astype(np.uint8)
        before = lo_from_masks(pre_slots[1:], width_m) if len(items) else width_m
        after = lo_from_masks(post_slots, width_m)
        sid = f'{bin_id}-{step}'
        out.append(Sample(
            stow_id=sid, bin_id=bin_id, stamp_ns=step * 14_000_000_000, chain_prev=prev,
            chain_step=step, intent=np.array([mode, *box, *sweep], dtype=np.float32),
            props=np.zeros(6, dtype=np.float32), pre_slots=pre_slots, post_slots=post_slots,
            pre_rgb=rgb.copy(), item=canon, induct_item=canon, induct_rgb=induct,
            bin_width_m=width_m,
            bin_height_m=0.3, lo_before_m=before, lo_after_m=after))
        rgb = rgb.copy()
        rgb[new] = induct[canon][0]
        items.append((x0, w, h))
        prev = sid
    return out
