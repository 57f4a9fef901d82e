# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Helpers of the training tests: stage-1 Samples built in code (boxes and ellipses)."""

import numpy as np

from forest_model.stage1.sample import Sample
from forest_model.types import ItemProps, StowIntent, StowMode


def _ellipse(r, cx, cy, ax, ay):
    ys, xs = np.mgrid[0:r, 0:r]
    return ((xs - cx) / ax) ** 2 + ((ys - cy) / ay) ** 2 <= 1.0


def _box(r, x1, y1, x2, y2):
    m = np.zeros((r, r), bool)
    m[y1:y2, x1:x2] = True
    return m


def make_samples(n: int, r: int = 16, seed: int = 0) -> list[Sample]:
    """Stows into a bin of items standing on the floor; the new item lands in its box."""
    rng = np.random.default_rng(seed)
    u = r / 16                                                  # pixels per unit
    out = []
    for i in range(n):
        n_pre = int(rng.integers(1, 3))
        pre = [np.zeros((r, r), bool)]
        for k in range(n_pre):
            x = int((1 + k * 5) * u)
            h = int(rng.integers(5, 11) * u)
            pre.append(_box(r, x, r - h, x + int(4 * u), r) if k % 2 == 0 else
                       _ellipse(r, x + 2 * u, r - h / 2, 2 * u, h / 2))
        x1 = int((1 + n_pre * 5) * u)
        w, h = int(rng.integers(3, 5) * u), int(rng.integers(5, 9) * u)
        c = r // 2
        item = _box(r, c - w // 2, c - h // 2, c - w // 2 + w, c - h // 2 + h)
        new = _box(r, x1, r - h, min(r, x1 + w), r)
        mode = StowMode(i % 2)
        place = (x1 / r, 0.2, min(1.0, (x1 + w) / r), 1.0)
        intent = StowIntent(mode, place, (0.0, 0.5, x1 / r, 1.0) if mode else None)
        post = [new] + [np.roll(m, -1 if mode else 0, axis=1) for m in pre[1:]]
        rgb = np.zeros((r, r, 3), np.uint8)
        for k, m in enumerate(pre[1:]):
            rgb[m] = (60 * (k + 1), 200 - 40 * k, 90)
        out.append(Sample(
            stow_id=f's{i}', bin_id='b', stamp_ns=i, chain_prev='', chain_step=0,
            intent=intent.as_vector(), props=ItemProps(rigid=bool(i % 2)).as_array(),
            pre_slots=np.stack(pre), post_slots=np.stack(post), pre_rgb=rgb, item=item,
            induct_item=item,
            induct_rgb=np.zeros((r, r, 3), np.uint8), bin_width_m=0.4, bin_height_m=0.4,
            lo_before_m=0.2, lo_after_m=0.1))
    return out
