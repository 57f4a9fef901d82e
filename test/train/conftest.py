# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Fixtures of the training tests: stage-1 Samples built in code (boxes and ellipses)."""

import numpy as np
import pytest

from forest_model.stage1.sample import Sample
from forest_model.types import ItemProps, StowIntent, StowMode
from forest_model.world.config import WorldConfig


def _ellipse(r, cx, cy, ax, ay):
    ys, xs = np.mgrid[0:r, 0:r]
    return ((xs - cx) / ax) ** 2 + ((ys - cy) / ay) ** 2 <= 1.0


def _box(r, x1, y1, x2, y2):
    m = np.zeros((r, r), bool)
    m[y1:y2, x1:x2] = True
    return m


def make_samples(n: int, r: int = 32, seed: int = 0) -> list[Sample]:
    """Stows into a bin of items standing on the floor; the new item lands in its box."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        n_pre = int(rng.integers(1, 4))
        pre = [np.zeros((r, r), bool)]
        for k in range(n_pre):
            x = 2 + k * 8
            h = int(rng.integers(8, 20))
            pre.append(_box(r, x, r - h, x + 6, r) if k % 2 == 0 else
                       _ellipse(r, x + 3, r - h / 2, 3, h / 2))
        x1 = 2 + n_pre * 8
        w, h = int(rng.integers(4, 8)), int(rng.integers(8, 16))
        item = _box(r, r // 2 - w // 2, r // 2 - h // 2, r // 2 - w // 2 + w, r // 2 - h // 2 + h)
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
            induct_rgb=np.zeros((r, r, 3), np.uint8), bin_width_m=0.4, bin_height_m=0.4,
            lo_before_m=0.2, lo_after_m=0.1))
    return out


@pytest.fixture
def tiny_config() -> WorldConfig:
    return WorldConfig(name='tiny', resolution=32, vae_widths=(8, 16, 32), patch=2,
                       rgb_patch=8, width=64, depth=2, heads=2, max_slots=8,
                       diffusion_steps=100)
