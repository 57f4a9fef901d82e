# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Overlay file names never follow a stow_id out of their folder; implausible items refused."""

import numpy as np
import pytest

from forest_model.bag import iter_events
from forest_model.errors import InvalidInputError
from forest_model.online.engine import overlay_path
from forest_model.stage1.canonical import check_induct, check_item_fits


@pytest.mark.parametrize('stow_id', ['../x', '/etc/passwd', 'a/b/c', 'L' * 300, 'ünï/cødé ✓',
                                     '..', '', '.hidden', 'C:\\win\\path', 'ok-id_1.2'])
def test_overlay_path_stays_in_its_folder(tmp_path, stow_id):
    path = overlay_path(tmp_path / 'overlays', 1234, stow_id)
    assert path.parent == (tmp_path / 'overlays').resolve()
    assert path.name.startswith('1234_') and path.suffix == '.png'
    assert len(path.name) <= 5 + 64 + 4
    assert all(c.isascii() and (c.isalnum() or c in '._-') for c in path.name)


def test_distinct_stamps_give_distinct_names(tmp_path):
    assert overlay_path(tmp_path, 1, 'a/b') != overlay_path(tmp_path, 2, 'a/b')


def test_plausible_induct_images_pass_and_noise_does_not(sample_test_bag):
    events = [e for _, e in zip(range(20), iter_events(sample_test_bag))]
    for e in events:
        mask = check_induct(e.induct_rgb)
        check_item_fits(mask, 400.0, e.bin_width_m, e.bin_height_m, 'induct_image')
    noise = np.random.default_rng(0).integers(0, 256, (120, 120, 3), dtype=np.uint8)
    with pytest.raises(InvalidInputError, match='no uniform tray'):
        check_induct(noise)
    full = np.full((50, 50, 3), 90, np.uint8)
    full[1:-1, 1:-1] = 250
    with pytest.raises(InvalidInputError, match='covers'):
        check_induct(full)
    with pytest.raises(InvalidInputError, match='larger than the bin'):
        check_item_fits(check_induct(events[0].induct_rgb), 400.0, 0.02, 0.02, 'induct_image')
