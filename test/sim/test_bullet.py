# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The bullet stow cell: real PyBullet worlds, a handful of stows, the bag contract's view."""

import ast
from itertools import islice
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from forest_model.bag import iter_events
from forest_model.cli import main
from forest_model.sim import SimConfig, branch_outcomes, generate_events
from forest_model.sim.bullet.cell import (
    FAMILIES,
    INDUCT_PX_PER_M,
    MATERIALS,
    RANDOMIZED,
    UNSEEN,
    UNSEEN_DISJOINT,
)
from forest_model.sim.engines import engine
from forest_model.sim.family import draw_cell
from forest_model.stage1.build import Stage1Config, build_sample
from forest_model.stage1.canonical import INDUCT_THRESHOLD, check_induct
from forest_model.stage1.filtering import Rejection

SIM = Path(__file__).resolve().parents[2] / 'forest_model' / 'sim'
BAGS = Path(__file__).resolve().parents[2] / 'bags'
CFG = SimConfig(height_px=48, engine='bullet', family='randomized')


@pytest.fixture(scope='module')
def events():
    return list(generate_events(8, 11, config=CFG, progress=False))


def test_events_follow_the_bag_contract(events):
    assert len(events) == 8
    for ev in events:
        h, w = ev.pre_rgb.shape[:2]
        assert h == 48 and abs(w - ev.bin_width_m / ev.bin_height_m * 48) <= 1
        assert ev.pre_labels.shape == (h, w) and ev.post_labels.shape == (h, w)
        assert ev.pre_labels.dtype == np.uint16 and ev.pre_rgb.dtype == np.uint8
        n_pre, n_post = int(ev.pre_labels.max()), int(ev.post_labels.max())
        assert set(np.unique(ev.pre_labels)) <= set(range(n_pre + 1))
        gt = ev.ground_truth
        assert len(gt.post_label_of_pre) == n_pre
        if ev.success and gt.new_item_post_label:
            assert 1 <= gt.new_item_post_label <= n_post
        assert ev.extras['engine'] == 'bullet'
    assert any(e.success for e in events)


def test_generation_is_deterministic(events):
    again = list(generate_events(2, 11, config=CFG, progress=False))
    for a, b in zip(events, again):
        assert a.stow_id == b.stow_id
        assert np.array_equal(a.pre_labels, b.pre_labels)
        assert np.array_equal(a.post_rgb, b.post_rgb)


def test_stage1_reads_the_induct_camera_at_its_scale(events):
    kept = 0
    for ev in events:
        sample = build_sample(ev, Stage1Config(induct_px_per_m=INDUCT_PX_PER_M))
        if ev.success and ev.ground_truth.new_item_post_label:
            kept += not isinstance(sample, Rejection)
        mask = check_induct(ev.induct_rgb, INDUCT_THRESHOLD)  # (h, w) the item's pixels
        rows, cols = np.nonzero(mask)
        # The item fills the image but for the 12 px tray margin on every side.
        h, w = ev.induct_rgb.shape[:2]
        assert abs((cols.max() - cols.min() + 1) - (w - 24)) <= 3
        assert abs((rows.max() - rows.min() + 1) - (h - 24)) <= 3
    assert kept >= 1


def test_branch_outcomes_share_the_pre_stow_state():
    outs = branch_outcomes(11, 0, 0, 2, CFG)
    assert len(outs) == 2
    assert np.array_equal(outs[0].pre_rgb, outs[1].pre_rgb)
    assert np.array_equal(outs[0].induct_rgb, outs[1].induct_rgb)


def test_the_material_sets_the_friction():
    eng = engine('bullet')
    rng = np.random.default_rng(0)
    cell = draw_cell('base', 0, 0, FAMILIES)
    world = eng.new_world(rng, cell)
    try:
        slides = {}
        for material in ('glossy', 'rubber'):
            spec = next(s for s in (eng.sample_item(rng, cell) for _ in range(200))
                        if s.kind == 'box' and s.material == material)
            assert spec.friction == pytest.approx(MATERIALS[material][0])
            item = world.add_item(spec, (0.05 + spec.width_m / 2, world.D / 2,
                                         spec.height_m / 2 + 0.001))
            world.settle(0.5)
            x0 = world.pose(item)[0][0]
            pb.resetBaseVelocity(item.body, (0.4, 0, 0), (0, 0, 0),
                                 physicsClientId=world.client)
            world.step(60)
            slides[material] = world.pose(item)[0][0] - x0
            world.remove_item(item)
        assert slides['glossy'] > slides['rubber'] + 0.02, slides
    finally:
        eng.close(world)


@pytest.mark.parametrize('name', UNSEEN_DISJOINT)
def test_unseen_ranges_lie_outside_the_training_ranges(name):
    lo_t, hi_t = RANDOMIZED.range_of(name)
    lo_u, hi_u = UNSEEN.range_of(name)
    assert hi_u < lo_t or lo_u > hi_t, (name, (lo_t, hi_t), (lo_u, hi_u))


def test_neither_engine_imports_the_other():
    for own, other in (('pymunk', 'bullet'), ('bullet', 'pymunk')):
        for path in (SIM / own).glob('*.py'):
            for node in ast.walk(ast.parse(path.read_text())):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
                for name in names:
                    assert not name.startswith(f'forest_model.sim.{other}'), (path, name)
                    assert name != other, (path, name)


def test_the_sample_bag_regenerates():
    """The first stows of bags/sample_bullet come back from their seed: the same labels and
    outcomes, the images within rounding (TinyRenderer and OpenCV's warp on this CPU)."""
    stored = list(islice(iter_events(BAGS / 'sample_bullet'), 2))
    fresh = list(generate_events(2, 7400, config=SimConfig(height_px=64, engine='bullet',
                                                            family='randomized'),
                                 progress=False))
    for a, b in zip(stored, fresh):
        assert (a.stow_id, a.stamp_ns, a.success) == (b.stow_id, b.stamp_ns, b.success)
        assert a.intent.as_vector().tolist() == b.intent.as_vector().tolist()
        for f in ('pre_labels', 'post_labels'):
            assert np.mean(getattr(a, f) != getattr(b, f)) < 0.01, (a.stow_id, f)
        for f in ('pre_rgb', 'post_rgb', 'induct_rgb'):
            diff = np.abs(getattr(a, f).astype(int) - getattr(b, f).astype(int))
            assert diff.mean() < 1.0, (a.stow_id, f)


def test_forest_sim_writes_a_bullet_bag(tmp_path, capsys):
    out = tmp_path / 'bag'
    assert main(['sim', '--events', '1', '--out', str(out), '--engine', 'bullet', '--height',
                 '32', '--seed', '11', '--chain-max', '1', '--no-progress']) == 0
    assert 'wrote 1 events' in capsys.readouterr().out
    events = list(iter_events(out))
    assert len(events) == 1 and events[0].pre_rgb.shape[0] == 32
