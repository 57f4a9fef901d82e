# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""World families: the base world unchanged, the unseen family held out by construction."""

from dataclasses import fields

import numpy as np
import pytest

from forest_model.errors import ConfigError
from forest_model.sim import SimConfig, generate_events
from forest_model.sim.family import (
    BASE,
    FAMILIES,
    RANDOMIZED,
    UNSEEN,
    UNSEEN_DISJOINT,
    CellSetting,
    draw_cell,
)


def test_base_family_is_the_original_world():
    assert draw_cell('base', 7, 3) == BASE == CellSetting()


@pytest.mark.parametrize('name', UNSEEN_DISJOINT)
def test_unseen_ranges_lie_outside_the_training_ranges(name):
    lo_t, hi_t = RANDOMIZED.range_of(name)
    lo_u, hi_u = UNSEEN.range_of(name)
    assert hi_u < lo_t or lo_u > hi_t, (name, (lo_t, hi_t), (lo_u, hi_u))


def test_base_values_lie_inside_the_training_ranges():
    for name, _ in RANDOMIZED.ranges:
        lo, hi = RANDOMIZED.range_of(name)
        value = np.asarray(getattr(BASE, name), dtype=np.float64)
        assert np.all((lo <= value) & (value <= hi)), name


@pytest.mark.parametrize('name', ['randomized', 'unseen'])
def test_cells_are_drawn_per_bin_and_reproducibly(name, test_seed):
    a = [draw_cell(name, test_seed, i) for i in range(20)]
    b = [draw_cell(name, test_seed, i) for i in range(20)]
    assert a == b
    assert len({c.size_scale for c in a}) == 20  # each bin its own cell
    for cell in a:
        assert abs(sum(cell.kind_weights) - 1.0) < 1e-9
        for f in fields(CellSetting):
            lo, hi = FAMILIES[name].range_of(f.name) if f.name != 'kind_weights' else (0, 1)
            v = np.asarray(getattr(cell, f.name), dtype=np.float64)
            assert np.all((lo <= v) & (v <= hi)), (f.name, v, lo, hi)


@pytest.mark.parametrize('name', ['randomized', 'unseen'])
def test_families_generate_valid_events(name, test_seed):
    events = list(generate_events(12, test_seed, config=SimConfig(height_px=64, family=name),
                                  progress=False))
    assert len(events) == 12
    for ev in events:
        assert ev.extras['family'] == name
        assert ev.pre_rgb.shape[0] == 64 and ev.pre_rgb.dtype == np.uint8
        assert ev.pre_labels.shape == ev.pre_rgb.shape[:2]


def test_unseen_induct_camera_differs():
    ev = next(generate_events(1, 5, config=SimConfig(height_px=64, family='unseen'),
                              progress=False))
    corner = ev.induct_rgb[:4, :4].reshape(-1, 3).mean(axis=0)
    assert np.abs(corner - np.array(UNSEEN.range_of('tray_rgb'))[[0]]).max() < 200
    assert corner[2] > corner[1]  # blue tray, not the base world's green one


def test_unknown_family_is_a_clear_error():
    with pytest.raises(ConfigError, match='world family'):
        SimConfig(family='mars')
