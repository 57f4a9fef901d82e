# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Linear Opportunity: the formula on gaps, on masks, and agreement with the physics state."""

import numpy as np
import pytest

from forest_model.errors import InvalidInputError
from forest_model.geometry import lo_from_gaps, lo_from_masks
from forest_model.sim import SimConfig, generate_events


def test_formula_drops_narrow_gaps():
    assert lo_from_gaps([(0.0, 0.1), (0.2, 0.21), (0.3, 0.35)]) == pytest.approx(0.15)


def test_masks_label_image_and_stack_agree():
    lab = np.zeros((10, 100), np.uint16)
    lab[5:, 10:30] = 1
    lab[:3, 31:60] = 2  # leaves a 1-column gap (0.01 m < 0.02 m) and a 40-column gap
    stack = np.stack([lab == 1, lab == 2])
    assert lo_from_masks(lab, 1.0) == pytest.approx(0.10 + 0.40)
    assert lo_from_masks(stack, 1.0) == lo_from_masks(lab, 1.0)
    with pytest.raises(InvalidInputError):
        lo_from_masks(lab, -1.0)


def test_mask_lo_close_to_exact_lo():
    errs = []
    for e in generate_events(15, 21, config=SimConfig(height_px=128), progress=False):
        errs.append(abs(lo_from_masks(e.post_labels, e.bin_width_m) - e.lo_after_m))
    assert np.median(errs) < 0.02
