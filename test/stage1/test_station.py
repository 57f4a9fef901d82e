# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The induct station: the side camera's view, the catalogue's dimensions, and the one
reading of the new item (stage1.build.read_station) with its fallbacks."""

from itertools import islice
import math
from pathlib import Path

from bag_edits import write_altered
import numpy as np
import pytest

from forest_model.bag import iter_events
from forest_model.bag.schema import TOPICS
from forest_model.errors import InvalidInputError
from forest_model.sim import SimConfig, generate_events
from forest_model.sim.bullet.cell import INDUCT_PX_PER_M as BULLET_PX
from forest_model.stage1.build import Stage1Config, read_station
from forest_model.stage1.canonical import check_induct, face_from_top, item_from_induct
from forest_model.types import ItemDimensions, check_dimensions

BAGS = Path(__file__).resolve().parents[2] / 'bags'


@pytest.fixture(scope='module')
def bullet_events():
    return list(generate_events(12, 7400, config=SimConfig(height_px=64, engine='bullet',
                                                           family='randomized'),
                                progress=False))


def _extent_m(mask):
    ys, xs = np.nonzero(mask)
    return (xs.max() - xs.min() + 1) / BULLET_PX, (ys.max() - ys.min() + 1) / BULLET_PX


def test_the_side_camera_sees_the_face_the_bin_will_see(bullet_events):
    """Width x height of the item as stowed (the top view shows width x depth): the side
    view's extent matches the catalogue's true edges within two pixels for rigid items."""
    checked = 0
    for e in bullet_events:
        assert e.induct_side_rgb is not None and e.induct_side_rgb.dtype == np.uint8
        if e.extras['kind'] == 'soft':   # a hinged chain: its segments show gaps
            continue
        w, h = _extent_m(check_induct(e.induct_side_rgb))
        tw, _ = _extent_m(check_induct(e.induct_rgb))
        assert abs(w - tw) <= 2 / BULLET_PX, e.stow_id       # the same width as the top view
        if e.dimensions is not None:                        # the height is one of its edges
            assert min(abs(h - x) for x in e.dimensions.edges_m) < 0.25 * h, e.stow_id
        checked += 1
    assert checked >= 6


def test_the_station_draws_from_its_own_stream(bullet_events):
    """The top-only family draws the same bins, items and images: only the side view goes."""
    top_only = list(generate_events(12, 7400, config=SimConfig(
        height_px=64, engine='bullet', family='top-only'), progress=False))
    for a, b in zip(bullet_events, top_only):
        assert b.induct_side_rgb is None
        assert a.stow_id == b.stow_id and np.array_equal(a.pre_rgb, b.pre_rgb)
        assert np.array_equal(a.induct_rgb, b.induct_rgb) and a.dimensions == b.dimensions


def test_catalogue_dimensions_are_noisy_and_sometimes_missing():
    events = list(generate_events(60, 7401, config=SimConfig(height_px=48, engine='bullet',
                                                             family='randomized'),
                                  progress=False))
    missing = sum(e.dimensions is None for e in events) / len(events)
    assert 0.05 <= missing <= 0.4                   # the cell's 20 %
    known = [e for e in events if e.dimensions is not None]
    assert all(e.dimensions.has_edges and list(e.dimensions.edges_m) ==
               sorted(e.dimensions.edges_m, reverse=True) for e in known)


def test_check_dimensions_refuses_what_no_catalogue_means():
    assert check_dimensions(0, 0, 0, 0) is None
    dims = check_dimensions(0.2, 0.1, 0.05, 0)
    assert dims.has_edges and math.isnan(dims.weight_kg)
    assert not check_dimensions(0, 0, 0, 1.5).has_edges
    for bad, word in (((math.nan, 0.1, 0.1, 0), 'length_m'), ((0.1, -0.1, 0.1, 0), 'width_m'),
                      ((0.1, 0.1, 12.0, 0), 'height_m'), ((0.1, 0.1, 0.1, 1e4), 'weight_kg'),
                      ((0.1, 0.1, math.inf, 0), 'height_m'), ((0.1, 0, 0, 0), '1 of 3')):
        with pytest.raises(InvalidInputError, match=word):
            check_dimensions(*bad)


def test_read_station_prefers_the_side_view_and_falls_back(bullet_events):
    e = next(x for x in bullet_events if x.dimensions is not None and x.extras['kind'] == 'box')
    size = dict(bin_width_m=e.bin_width_m, bin_height_m=e.bin_height_m)
    cfg = Stage1Config(induct_px_per_m=BULLET_PX)
    side = read_station(e.induct_rgb, e.induct_side_rgb, e.dimensions, cfg, **size)
    assert side.source == 'side' and not side.warnings and side.mask.shape == (64, 64)
    est = read_station(e.induct_rgb, None, e.dimensions, cfg, **size)
    top = read_station(e.induct_rgb, None, None, cfg, **size)
    assert (est.source, top.source) == ('top+dimensions', 'top')
    legacy, _ = item_from_induct(e.induct_rgb, induct_px_per_m=BULLET_PX, resolution=64, **size)
    assert np.array_equal(top.mask, legacy)     # exact: the same reading of the same image
    # the estimate is closer to the side view's item than the top view is (a box: a rectangle)
    def iou(a, b):
        return (a & b).sum() / (a | b).sum()
    assert iou(est.mask, side.mask) > iou(top.mask, side.mask)
    # a side image that shows no item: the top view, and the reason
    blank = np.full_like(e.induct_side_rgb, 90)
    got = read_station(e.induct_rgb, blank, e.dimensions, cfg, **size)
    assert got.source == 'top+dimensions' and 'induct_side_image' in got.warnings[0]
    # the config decides what is read
    only_top = read_station(e.induct_rgb, e.induct_side_rgb, e.dimensions,
                            Stage1Config(induct_px_per_m=BULLET_PX, item_views='top'), **size)
    assert only_top.source == 'top' and np.array_equal(only_top.mask, top.mask)  # exact: same


def test_face_from_top_takes_the_edge_the_top_view_does_not_show():
    top = np.zeros((60, 80), bool)
    top[10:40, 10:70] = True          # 60 x 30 px: width 0.2 m, depth 0.1 m at 300 px/m
    face, rgb = face_from_top(top, np.zeros((60, 80, 3), np.uint8), (0.1, 0.25, 0.2), 300.0)
    assert face.shape == (75, 60) and face.all() and rgb.shape == (75, 60, 3)


def test_side_view_and_dimensions_survive_a_bag(bullet_events, tmp_path):
    back = list(iter_events(write_altered(tmp_path / 'b', bullet_events, lambda *_: None)))
    assert len(back) == len(bullet_events)
    for a, b in zip(bullet_events, back):
        assert np.array_equal(a.induct_side_rgb, b.induct_side_rgb)
        assert a.dimensions == b.dimensions   # exact: float32 values written and read back
        assert not b.extras


def test_bags_from_before_read_unchanged():
    """The committed bullet sample bag predates the station's parts: no side view, no
    dimensions, and stage 1 reads its top view as before."""
    for e in islice(iter_events(BAGS / 'sample_bullet'), 4):
        assert e.induct_side_rgb is None and e.dimensions is None and not e.extras
        got = read_station(e.induct_rgb, None, None, Stage1Config(induct_px_per_m=BULLET_PX),
                           bin_width_m=e.bin_width_m, bin_height_m=e.bin_height_m)
        assert got.source == 'top'


def test_an_implausible_catalogue_record_costs_only_itself(bullet_events, tmp_path):
    e = next(x for x in bullet_events if x.dimensions is not None)

    def nan_height(_, topic, msg):
        if topic == TOPICS['dimensions'].name:
            msg.height_m = float('nan')
    (back,) = list(iter_events(write_altered(tmp_path / 'b', [e], nan_height)))
    assert back.dimensions is None and 'height_m' in back.extras['dropped'][0]
    assert np.array_equal(back.induct_side_rgb, e.induct_side_rgb)
    assert isinstance(e.dimensions, ItemDimensions)
