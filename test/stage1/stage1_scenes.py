# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Hand-built stow scenes for the stage 1 tests: textured rectangles on a dark bin."""

import numpy as np

from forest_model.types import ItemProps, StowEvent, StowIntent, StowMode

H, W = 120, 180


def render(items, seed=0, gain=1.0):
    """items: (x, y, w, h, rgb) in pixels -> (rgb, labels); label k = k-th item."""
    rng = np.random.default_rng(seed)
    rgb = np.full((H, W, 3), 40.0)
    labels = np.zeros((H, W), np.uint16)
    for k, (x, y, w, h, col) in enumerate(items, 1):
        stripes = 12.0 * ((np.arange(w) // 3) % 2)  # vertical stripe texture
        rgb[y:y + h, x:x + w] = np.asarray(col, float) + stripes[None, :, None]
        labels[y:y + h, x:x + w] = k
    rgb = rgb * gain + rng.normal(0, 2, rgb.shape)
    return np.clip(rgb, 0, 255).astype(np.uint8), labels


def induct_image(col=(30, 30, 220), size=(60, 30)):
    img = np.full((100, 100, 3), 220, np.uint8)
    h, w = size
    img[50 - h // 2:50 + h // 2, 50 - w // 2:50 + w // 2] = col
    return img


def make_event(pre_items, post_items, placement=(0.3, 0.3, 0.5, 1.0), sweep=None, **kw):
    """A StowEvent from item lists; keyword arguments override StowEvent fields."""
    pre_rgb, pre_labels = render(pre_items, seed=1)
    post_rgb, post_labels = render(post_items, seed=2, gain=kw.pop('gain', 1.0))
    mode = StowMode.SWEEP_INSERT if sweep else StowMode.DIRECT_INSERT
    fields = dict(stow_id='s0', bin_id='b0', stamp_ns=1,
                  intent=StowIntent(mode, placement, sweep), props=ItemProps(),
                  bin_width_m=0.6, bin_height_m=0.4, pre_rgb=pre_rgb, post_rgb=post_rgb,
                  induct_rgb=induct_image(), pre_labels=pre_labels, post_labels=post_labels,
                  lo_before_m=0.3, lo_after_m=0.2)
    fields.update(kw)
    return StowEvent(**fields)


RED, GREEN, BLUE, YELLOW = (200, 30, 30), (30, 190, 30), (30, 30, 220), (210, 200, 40)
#: A typical direct insert: red and green stay, blue is stowed between them.
PRE = [(10, 60, 30, 60, RED), (120, 50, 40, 70, GREEN)]
POST = [(125, 50, 40, 70, GREEN), (60, 40, 30, 80, BLUE), (5, 60, 30, 60, RED)]
