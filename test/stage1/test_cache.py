# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""build-dataset on real bags in tmp_path: shards, chain links, reuse, SampleCache, the CLI."""

import json

import numpy as np
import pytest

from forest_model.bag import BagWriter
from forest_model.cli import main
from forest_model.errors import BagFormatError
from forest_model.stage1 import SampleCache, Stage1Config, build_sample
from forest_model.stage1.cache import chain_links
from forest_model.stage1.dataset import build_dataset

from .stage1_scenes import BLUE, GREEN, POST, PRE, RED, make_event

CONFIG = Stage1Config(resolution=32, induct_px_per_m=400.0)
SWEEP_POST = [(125, 50, 40, 70, GREEN), (50, 40, 30, 80, BLUE), (20, 60, 30, 60, RED)]


def events(prefix, bin_id, t0):
    good = make_event(PRE, POST, stow_id=f'{prefix}-0', bin_id=bin_id, stamp_ns=t0)
    sweep = make_event(PRE, SWEEP_POST, placement=(0.2, 0.3, 0.5, 1.0),
                       sweep=(0.0, 0.3, 0.5, 1.0), stow_id=f'{prefix}-1', bin_id=bin_id,
                       stamp_ns=t0 + 10**10)
    bad = make_event(PRE, POST[:2], stow_id=f'{prefix}-2', bin_id=bin_id, stamp_ns=t0 + 2 * 10**10)
    after_bad = make_event(PRE, POST, stow_id=f'{prefix}-3', bin_id=bin_id,
                           stamp_ns=t0 + 3 * 10**10)
    return [good, sweep, bad, after_bad]


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('bags')
    paths = []
    for k in range(2):
        path = root / f'bag{k}'
        with BagWriter(path) as writer:
            for ev in events(f'b{k}', f'bin-{k}', 10**18 + k * 10**12):
                writer.write_event(ev)
        paths.append(path)
    return paths


def test_chain_links_restart_after_a_rejection():
    links = chain_links([('c', 'x', 3, True), ('a', 'x', 1, True), ('b', 'x', 2, True),
                         ('d', 'x', 4, False), ('e', 'x', 5, True), ('z', 'y', 1, True)])
    assert links == {'a': ('', 0), 'b': ('a', 1), 'c': ('b', 2), 'e': ('', 0), 'z': ('', 0)}


def test_build_read_reuse(bags, tmp_path, capsys):
    out = tmp_path / 'cache'
    summary = build_dataset(bags, out, CONFIG, workers=2, shard_size=2, progress=False)
    assert (summary.events, summary.kept, summary.reused) == (8, 6, False)
    assert summary.rejected['count_mismatch'] == 2
    index = json.loads((out / 'index.json').read_text())
    assert index['counts'] == {'events': 8, 'kept': 6, 'rejected': 2}
    assert len(index['shards']) == 4 and all(f['size'] > 0 for f in index['inputs'])
    cache = SampleCache(out)
    assert len(cache) == 6 and cache.resolution == 32
    by_id = {s.stow_id: s for s in cache}
    assert by_id['b0-1'].chain_prev == 'b0-0' and by_id['b0-1'].chain_step == 1
    assert by_id['b0-3'].chain_prev == '' and by_id['b0-3'].chain_step == 0
    # Round trip: the cached sample equals build_sample on the same event.
    direct = build_sample(events('b1', 'bin-1', 10**18 + 10**12)[1], CONFIG)
    cached = by_id['b1-1']
    for name in ('pre_slots', 'post_slots', 'pre_rgb', 'item', 'induct_rgb', 'intent', 'props'):
        assert np.array_equal(getattr(cached, name), getattr(direct, name)), name
    assert cached.mode == 1 and cached.lo_after_m == pytest.approx(0.2)
    assert len(cache.filter(1)) == 2 and all(s.mode == 1 for s in cache.filter(1))
    assert len(SampleCache(out, mode=0)) == 4
    assert cache[-1].stow_id == cache[5].stow_id
    with pytest.raises(IndexError):
        cache[6]
    again = build_dataset(bags, out, CONFIG, workers=1, progress=False)
    assert again.reused and again.kept == 6
    rebuilt = build_dataset(bags, out, Stage1Config(resolution=16, induct_px_per_m=400.0),
                            progress=False)
    assert not rebuilt.reused and SampleCache(out).resolution == 16


def test_cli(bags, tmp_path, capsys):
    out = tmp_path / 'cli-cache'
    assert main(['build-dataset', str(bags[0]), '--out', str(out), '--resolution', '16']) == 0
    text = capsys.readouterr().out
    assert 'kept: 3' in text and 'rejected count_mismatch: 1' in text
    assert main(['build-dataset', str(bags[0]), '--out', str(out), '--resolution', '16']) == 0
    assert 'reusing the cache' in capsys.readouterr().out
    assert main(['build-dataset', str(tmp_path / 'missing'), '--out', str(out)]) == 1
    with pytest.raises(BagFormatError, match='not a sample cache'):
        SampleCache(tmp_path)
