# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The learned placement prior: its input planes, training, the world model's use of it,
checkpoints and `forest train --stage placement`."""

import json

import numpy as np
import pytest
import torch

from forest_model.cli import main
from forest_model.errors import CheckpointError, ConfigError
from forest_model.geometry import copy_paste, copy_paste_gravity
from forest_model.stage1.sample import Sample
from forest_model.train.placement_train import (
    evaluate_placement,
    stack_placement_data,
    train_placement,
)
from forest_model.train.recipes import PlacementRecipe, Recipe
from forest_model.train.world_train import checkpoint_dict
from forest_model.types import ItemProps, StowIntent, StowMode
from forest_model.world.checkpoint import save_checkpoint
from forest_model.world.config import WorldConfig
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.placement import (
    FEATURES,
    PlacementConfig,
    PlacementNet,
    placement_features,
    predict_placements,
    project_to_item,
)
from forest_model.world.vae import MaskVAE

R = 16


def packed_stows(n: int, seed: int) -> list[Sample]:
    """Direct inserts into a box twice the item's width beside a standing neighbour; the
    item ends packed against the neighbour (as a bookshelf-packing robot stows), so
    copy-paste + gravity, which centres it in the box, is off by half its width."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        left = int(rng.integers(1, 5))                      # neighbour's right edge
        w, h = int(rng.integers(2, 4)), int(rng.integers(4, 8))
        pre = np.zeros((2, R, R), bool)
        pre[1, R - 8:, 0:left] = True
        item = np.zeros((R, R), bool)
        item[R // 2 - h // 2:R // 2 - h // 2 + h, R // 2 - w // 2:R // 2 - w // 2 + w] = True
        post = pre.copy()
        post[0, R - h:, left:left + w] = True
        intent = StowIntent(StowMode.DIRECT_INSERT, (left / R, 0.2, (left + 2 * w) / R, 1.0))
        out.append(Sample(
            stow_id=f'p{i}', bin_id=f'b{i}', stamp_ns=i, chain_prev='', chain_step=0,
            intent=intent.as_vector(), props=ItemProps().as_array(), pre_slots=pre,
            post_slots=post, pre_rgb=np.zeros((R, R, 3), np.uint8), item=item, induct_item=item,
            induct_rgb=np.zeros((R, R, 3), np.uint8), bin_width_m=0.4, bin_height_m=0.4,
            lo_before_m=0.2, lo_after_m=0.1))
    return out


def test_placement_features_are_the_named_planes():
    s = packed_stows(1, 0)[0]
    planes = placement_features(s.pre_slots, s.item, s.intent)
    assert planes.shape == (len(FEATURES), R, R) and planes.dtype == np.float32
    assert np.array_equal(planes[0] > 0, s.pre_slots[1])
    assert np.array_equal(planes[1] > 0, copy_paste_gravity(s.pre_slots, s.item, s.intent)[0])
    assert np.array_equal(planes[2] > 0, copy_paste(s.pre_slots, s.item, s.intent)[0])
    x1, y1, x2, y2 = s.intent[1:5]
    cols = np.flatnonzero(planes[3].any(0))
    assert cols[0] == int(np.floor(x1 * R)) and cols[-1] == int(np.ceil(x2 * R)) - 1
    assert not planes[4].any() and not planes[5].any()     # a direct insert: no sweep planes
    assert np.array_equal(planes[6] > 0, s.item)


def test_placement_net_maps_planes_to_one_logit_per_pixel():
    for res in (16, 64):
        net = PlacementNet(PlacementConfig(resolution=res, widths=(4, 4, 8, 8)))
        assert net(torch.zeros(3, len(FEATURES), res, res)).shape == (3, res, res)
    with pytest.raises(ConfigError, match='multiple of 8'):
        PlacementConfig(resolution=20)


def test_an_empty_prediction_falls_back_to_copy_paste_gravity():
    net = PlacementNet(PlacementConfig(resolution=R, widths=(4, 4, 4, 4)))
    with torch.no_grad():
        net.head.bias.fill_(-1e4)                           # predicts no pixel anywhere
    s = packed_stows(1, 1)[0]
    mask = predict_placements(net, [(s.pre_slots, s.item, s.intent)])[0]
    assert np.array_equal(mask, copy_paste_gravity(s.pre_slots, s.item, s.intent)[0])


def test_projection_puts_the_item_shape_where_the_probabilities_are():
    item = np.zeros((R, R), bool)
    item[2:8, 3:5] = True                                   # 6 tall, 2 wide, anywhere
    prob = np.zeros((R, R), np.float32)
    prob[9:16, 9:12] = 0.7                                  # a hedged blob, wider than it
    out = project_to_item(prob, item)
    assert out.sum() == item.sum()                          # the item's own size
    ys, xs = np.nonzero(out)
    assert ys.min() >= 9 and ys.max() <= 15 and xs.min() >= 9 and xs.max() <= 11
    lying = np.zeros((R, R), np.float32)
    lying[13:15, 2:9] = 0.9                                 # the item fell over
    ys, xs = np.nonzero(project_to_item(lying, item))
    assert (ys.max() - ys.min() + 1, xs.max() - xs.min() + 1) == (2, 6)
    assert project_to_item(prob, np.zeros((R, R), bool)) is None
    # predict_placements projects only for networks configured to
    assert PlacementConfig.from_dict({'resolution': R}).project is False   # stored before
    assert PlacementConfig(resolution=R).project is True


def test_the_placement_prior_learns_what_copy_paste_gravity_misses(test_seed):
    """Trained on packed stows it places their item better than copy-paste + gravity, which
    is measured on the same stows in the same run (held-out stows of another seed)."""
    train, held = packed_stows(64, test_seed), packed_stows(32, 1000 + test_seed)
    res = train_placement(train, held, PlacementConfig(resolution=R, widths=(8, 8, 16, 16)),
                          PlacementRecipe(iters=300, batch_size=16, lr=3e-3, eval_every=0),
                          seed=test_seed, progress=False)
    _, direct, _ = res.eval_history[-1]
    assert res.baseline[0] < 0.6                            # the packed offset costs CP+G
    assert direct > res.baseline[0] + 0.2, (direct, res.baseline)
    again = evaluate_placement(res.net, *stack_placement_data(held))
    assert again[0] == pytest.approx(direct)                # one computation, the same result


def _tiny_world(learned: bool) -> WorldConfig:
    return WorldConfig(name='tiny', resolution=R, vae_widths=(8, 16, 16), patch=2, rgb_patch=8,
                       width=32, depth=1, heads=2, max_slots=4, diffusion_steps=50,
                       learned_prior=learned)


def test_the_world_model_encodes_the_new_item_prior_with_its_placement_net(tmp_path):
    torch.manual_seed(0)
    config = _tiny_world(True)
    net = PlacementNet(PlacementConfig(resolution=R, widths=(4, 4, 4, 4)))
    with pytest.raises(ConfigError, match='placement network'):
        WorldModel(config, ForestDiT(config), MaskVAE(config.vae))
    model = WorldModel(config, ForestDiT(config), MaskVAE(config.vae), placement=net)
    s = packed_stows(1, 2)[0]
    intent = StowIntent.from_vector(s.intent)
    stow = model.encode(s.pre_slots, s.pre_rgb, s.item, s.props, [intent])[0]
    want = predict_placements(net, [(s.pre_slots, s.item, s.intent)])[0]
    assert np.array_equal(stow.prior_masks[0], want)
    # The checkpoint carries the network; a learned-prior checkpoint without it is refused.
    rec = Recipe(name='tiny', model=config)
    data = checkpoint_dict(rec, model.dit, model.dit, model.vae, 1, placement=net)
    data = {k: v for k, v in data.items() if k != 'model'}
    save_checkpoint(data, tmp_path / 'w.pt')
    loaded = WorldModel.load(tmp_path / 'w.pt')
    again = loaded.encode(s.pre_slots, s.pre_rgb, s.item, s.props, [intent])[0]
    assert np.array_equal(again.prior_masks[0], want)
    pred = loaded.predict(s.pre_slots, s.pre_rgb, s.item, s.props, [intent], steps=2)[0]
    assert pred.slots.shape == (2, R, R)
    del data['placement']
    save_checkpoint(data, tmp_path / 'bad.pt')
    with pytest.raises(CheckpointError, match='no placement network'):
        WorldModel.load(tmp_path / 'bad.pt')
    with pytest.raises(ConfigError, match='no prior to learn'):
        config.with_(slot_prior=False, residual_prior=False)


def test_forest_train_placement_then_world_with_the_learned_prior(tmp_path):
    bag, cache = tmp_path / 'bag', tmp_path / 'cache'
    assert main(['sim', '--events', '30', '--seed', '5', '--height', '64', '--out', str(bag),
                 '--no-progress']) == 0
    assert main(['build-dataset', str(bag), '--out', str(cache)]) == 0
    common = ['--cache', str(cache), '--no-progress', '--threads', '1']
    vae, place, world = tmp_path / 'vae.pt', tmp_path / 'place.pt', tmp_path / 'world.pt'
    assert main(['train', '--stage', 'vae', '--out', str(vae), '--iters', '2',
                 '--batch-size', '8', *common]) == 0
    assert main(['train', '--stage', 'placement', '--out', str(place), '--iters', '2',
                 '--batch-size', '4', '--holdout', '2', *common]) == 0
    assert (tmp_path / 'place.png').is_file()
    stored = torch.load(place, weights_only=True)
    assert stored['format'] == 'forest-placement' and 'placement' in stored
    args = ['train', '--stage', 'world', '--vae', str(vae), '--out', str(world), '--iters', '2',
            '--batch-size', '4', '--eval-every', '0', '--holdout', '2', '--depth', '1', *common]
    # the learned prior (the cpu recipe's) needs its network; a network for a model without
    # the learned prior is a mistake
    assert main([*args, '--learned-prior']) == 1
    assert main([*args, '--no-learned-prior', '--placement', str(place)]) == 1
    assert main([*args, '--placement', str(place)]) == 0
    full = torch.load(world, weights_only=True)
    assert full['config']['learned_prior'] and 'placement' in full
    model = WorldModel.load(world)
    assert model.placement is not None
    # forest eval scores the placement prior on its own beside FOREST
    ev = tmp_path / 'ev'
    assert main(['eval', '--checkpoint', str(world), '--bags', str(bag), '--out', str(ev),
                 '--cache', str(cache), '--steps', '1', '--samples', '1', '--no-dlo',
                 '--no-multistow', '--qualitative', '0', '--threads', '1']) == 0
    methods = json.loads((ev / 'metrics.json').read_text())['methods']
    assert methods[:4] == ['copy_paste', 'cp_gravity', 'cp_gravity_node', 'placement']
    assert 'forest' in methods
    assert 'Placement prior (U-Net)' in (ev / 'report.md').read_text()
    # a world checkpoint holding a network serves as --placement too
    assert main([*args, '--learned-prior', '--placement', str(world), '--out',
                 str(tmp_path / 'w2.pt')]) == 0
    # adapting: the placement stage starts from a checkpoint's network, and the world stage
    # from --init keeps its checkpoint's network unless --placement names another
    tuned = tmp_path / 'tuned.pt'
    assert main(['train', '--stage', 'placement', '--recipe', 'adapt', '--init', str(world),
                 '--out', str(tuned), '--iters', '1', '--batch-size', '4', '--holdout', '2',
                 *common]) == 0
    assert torch.load(tuned, weights_only=True)['recipe']['placement']['iters'] == 1
    assert main(['train', '--stage', 'placement', '--init', str(vae), '--out', str(tuned),
                 '--iters', '1', *common]) == 1                    # a VAE holds no network
    # no held-out stows: the adapt recipe's keep_best (which may keep the start with its own
    # network) has nothing to choose on, so the run's network is the one it trained with
    init = ['train', '--stage', 'world', '--recipe', 'adapt', '--init', str(world), '--iters',
            '1', '--batch-size', '4', '--eval-every', '0', '--holdout', '0', *common]
    assert main([*init, '--out', str(tmp_path / 'a1.pt')]) == 0
    assert main([*init, '--placement', str(tuned), '--out', str(tmp_path / 'a2.pt')]) == 0
    kept = WorldModel.load(tmp_path / 'a1.pt').placement.state_dict()
    swapped = WorldModel.load(tmp_path / 'a2.pt').placement.state_dict()
    first = WorldModel.load(world).placement.state_dict()
    assert all(torch.equal(kept[k], first[k]) for k in first)  # exact: weights copied as stored
    assert not all(torch.equal(swapped[k], first[k]) for k in first)  # exact: copied or not
