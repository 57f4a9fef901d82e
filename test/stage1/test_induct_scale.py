# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The induct camera's scale is configuration (--induct-px-per-m, Stage1Config): the induct item
placed on the model grid follows it, and a bad value is refused naming the field."""

import numpy as np

from forest_model.cli import main
from forest_model.sim.family import BASE
from forest_model.stage1.build import Stage1Config, induct_px_per_m
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.canonical import INDUCT_PX_PER_M


def test_induct_scale_sets_the_induct_item_size(tmp_path, capsys):
    bag = tmp_path / 'bag'
    assert main(['sim', '--events', '8', '--seed', '11', '--height', '64', '--out', str(bag),
                 '--no-progress']) == 0
    areas = {}
    for px in ('400', '800'):
        out = tmp_path / f'cache_{px}'
        assert main(['build-dataset', str(bag), '--out', str(out),
                     '--induct-px-per-m', px]) == 0
        areas[px] = {s.stow_id: int(s.induct_rgb.any(axis=-1).sum()) for s in SampleCache(out)}
    both = [k for k in areas['400'] if k in areas['800'] and areas['400'][k] > 20]
    assert both
    # the same induct image read at twice the scale: the item is half as wide and high
    ratio = np.median([areas['800'][k] / areas['400'][k] for k in both])
    assert 0.18 < ratio < 0.35, ratio
    assert main(['build-dataset', str(bag), '--out', str(tmp_path / 'bad'),
                 '--induct-px-per-m', '0']) == 1
    assert 'induct_px_per_m' in capsys.readouterr().err


def test_the_default_induct_scale_is_the_simulated_base_cells():
    # stage 1 owns the default (a cell setting); the simulator's base cell renders at it, so
    # bags simulated without --world read at the right scale with no flag.
    assert BASE.induct_px_per_m == INDUCT_PX_PER_M
    assert induct_px_per_m(Stage1Config()) == INDUCT_PX_PER_M
    assert induct_px_per_m(Stage1Config(induct_px_per_m=320.0)) == 320.0
