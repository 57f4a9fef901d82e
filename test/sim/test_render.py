# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Rendering: image sizes, induct silhouette recoverable at INDUCT_PX_PER_M."""

import numpy as np

from forest_model.sim import INDUCT_PX_PER_M, TRAY_RGB, sample_item
from forest_model.sim.pymunk.render import render_induct


def test_induct_silhouette_has_documented_scale():
    rng = np.random.default_rng(0)
    for _ in range(20):
        spec = sample_item(rng)
        img = render_induct(spec, rng)
        diff = np.abs(img.astype(int) - np.array(TRAY_RGB)).max(axis=2)
        ys, xs = np.nonzero(diff > 25)
        w, h = xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
        assert abs(w - spec.width_m * INDUCT_PX_PER_M) <= 2, spec
        assert abs(h - spec.height_m * INDUCT_PX_PER_M) <= 2, spec


def test_bin_image_matches_bin_aspect():
    from forest_model.sim import SimConfig, generate_events
    e = next(generate_events(1, 4, config=SimConfig(height_px=80), progress=False))
    h, w = e.pre_rgb.shape[:2]
    assert h == 80 and abs(w - round(80 * e.bin_width_m / e.bin_height_m)) <= 1
    assert e.pre_labels.shape == (h, w) and e.pre_labels.dtype == np.uint16
