# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ARMBench-style directory: writer, converter on good and broken input, CLI exit codes."""

import json
import shutil

import numpy as np

from forest_model.armbench import convert, write_stow_dir
from forest_model.bag import iter_events
from forest_model.cli import main
from forest_model.sim import SimConfig, generate_events


def _make(root, n=5):
    evs = list(generate_events(n, 77, config=SimConfig(height_px=48), progress=False))
    for e in evs:
        write_stow_dir(e, root)
    return evs


def test_convert_good_directory(tmp_path):
    evs = _make(tmp_path / 'ab')
    report = convert(tmp_path / 'ab', tmp_path / 'bag', progress=False)
    assert report.converted == len(evs) and not report.failed
    back = list(iter_events(tmp_path / 'bag'))
    assert [b.stow_id for b in back] == [e.stow_id for e in evs]
    for a, b in zip(evs, back):
        assert a.intent == b.intent and a.props == b.props and a.success == b.success
        assert np.array_equal(a.pre_labels, b.pre_labels)  # PNG label maps are lossless
        assert np.abs(a.pre_rgb.astype(int) - b.pre_rgb).mean() < 8  # JPEG


def test_convert_broken_directory(tmp_path, capsys):
    evs = _make(tmp_path / 'ab', 6)
    stows = tmp_path / 'ab' / 'Stows'
    (stows / evs[0].stow_id / 'InductRGB.jpg').unlink()
    (stows / evs[1].stow_id / 'annotation.json').write_text('{"stow_id": ')
    ann = json.loads((stows / evs[2].stow_id / 'annotation.json').read_text())
    ann['intent']['placement_box'] = [0.2, 0.1, 1.7, 0.9]
    (stows / evs[2].stow_id / 'annotation.json').write_text(json.dumps(ann))
    shutil.copytree(stows / evs[3].stow_id, stows / 'zz-duplicate')
    rc = main(['armbench2bag', str(tmp_path / 'ab'), str(tmp_path / 'bag')])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'InductRGB.jpg: missing image' in out
    assert 'annotation.json: corrupt JSON' in out
    assert 'placement_box' in out and '1.7' in out
    assert 'duplicates' in out and 'stow_id' in out
    assert 'converted 3 events, skipped 4' in out
    assert len(list(iter_events(tmp_path / 'bag'))) == 3


def test_convert_nothing_is_an_error(tmp_path, capsys):
    (tmp_path / 'ab' / 'Stows').mkdir(parents=True)
    assert main(['armbench2bag', str(tmp_path / 'ab'), str(tmp_path / 'bag')]) == 1
    assert main(['armbench2bag', str(tmp_path / 'none'), str(tmp_path / 'bag')]) == 1
    assert 'Stows' in capsys.readouterr().err
