# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Shapes and masks of every token stream, slot shuffling, intent and position embeddings."""

import torch

from forest_model.world.batch import collate
from forest_model.world.dit import ForestDiT
from forest_model.world.embeddings import IntentEmbedder, box_coverage, sincos_2d, sincos_features
from forest_model.world.tokens import StowTokenizer, patchify, unpatchify

from .world_fixtures import random_stows


def test_patchify_round_trip(tiny_config):
    x = torch.randn(5, 4, 8, 8)
    tok = patchify(x, 2)
    assert tok.shape == (5, 16, 16)
    assert torch.equal(unpatchify(tok, 2, 4), x)  # exact: a reshape moves values, no arithmetic
    # token 1 is the patch right of token 0
    assert torch.equal(tok[0, 1].view(4, 2, 2), x[0, :, 0:2, 2:4])  # exact: pure indexing


def test_sincos_shapes():
    assert sincos_features(torch.rand(3, 4), 32).shape == (3, 4, 32)
    pos = sincos_2d(64, 4)
    assert pos.shape == (16, 64)
    assert len({tuple(row.tolist()) for row in pos}) == 16      # all positions distinct


def test_token_streams_shapes_and_segments(tiny_config):
    cfg = tiny_config
    stows = random_stows(cfg, [3, 1, 5, 3])
    batch = collate(stows, max_slots=cfg.max_slots)
    assert batch.n_slots == (1, 3, 3, 5)                        # sorted by slot count
    assert batch.post.shape == (12, 4, 4, 4) and batch.pre.shape == (8, 4, 4, 4)
    tok = StowTokenizer(cfg)
    t = cfg.tokens_per_slot                                    # 4
    noisy = tok.noisy_tokens(batch.post, tok.slot_tokens(batch))
    assert noisy.shape == (12 * t, cfg.width)
    cond, per_stow = tok.condition_tokens(batch)
    t_rgb = (cfg.resolution // cfg.rgb_patch) ** 2             # 16
    expected = [(s - 1) * t + t_rgb + t + 1 for s in batch.n_slots]
    assert per_stow == expected and cond.shape == (sum(expected), cfg.width)
    layout = tok.layout(batch.n_slots, per_stow)
    assert layout.q_seg.tolist() == sum(([i] * s * t for i, s in enumerate(batch.n_slots)), [])
    assert torch.equal(torch.bincount(layout.kv_seg), torch.tensor(expected))  # exact: ints
    # stows 1 and 2 have equal lengths and form one group
    assert [g.n for g in layout.groups] == [1, 2, 1]
    mask = layout.q_seg[:, None] == layout.kv_seg[None, :]     # block diagonal
    assert mask.sum() == sum(s * t * k for s, k in zip(batch.n_slots, expected))


def test_ablations_drop_their_tokens(tiny_config):
    stows = random_stows(tiny_config, [2, 4])
    batch = collate(stows, max_slots=tiny_config.max_slots)
    t = tiny_config.tokens_per_slot
    for use_rgb, use_props in ((False, True), (True, False), (False, False)):
        cfg = tiny_config.with_(use_rgb=use_rgb, use_props=use_props)
        _, per_stow = StowTokenizer(cfg).condition_tokens(batch)
        t_rgb = 16 if use_rgb else 0
        assert per_stow == [(s - 1) * t + t_rgb + t + int(use_props) for s in batch.n_slots]


def test_slot_shuffling_same_on_pre_and_post(tiny_config):
    stows = random_stows(tiny_config, [6, 6])
    g = torch.Generator().manual_seed(3)
    a = collate(stows, max_slots=8, generator=g)
    b = collate(stows, max_slots=8, generator=g)
    for batch in (a, b):
        post = batch.post_ids.view(2, 6)
        assert (post[:, 0] == 0).all()                          # new item keeps slot 0
        assert torch.equal(post[:, 1:].flatten(), batch.pre_ids)  # exact: integer slot ids
        for row in post[:, 1:]:
            assert len(set(row.tolist())) == 5 and row.min() >= 1 and row.max() <= 7
    assert not torch.equal(a.post_ids, b.post_ids)  # exact: integer ids; a new draw every step
    fixed = collate(stows, max_slots=8)
    assert fixed.post_ids.tolist() == [0, 1, 2, 3, 4, 5] * 2


def test_box_coverage_rasterizes_boxes_on_the_grid():
    boxes = torch.tensor([[0.25, 0.5, 0.75, 1.0],       # columns 1-2, rows 2-3 of 4
                          [0.0, 0.0, 0.125, 0.25],      # half of cell (0, 0)
                          [0.0, 0.0, 0.0, 0.0]])        # no sweep: covers nothing
    cov = box_coverage(boxes, 4)
    assert cov.shape == (3, 4, 4)
    expected = torch.zeros(4, 4)
    expected[2:, 1:3] = 1
    assert torch.equal(cov[0], expected)  # exact: edges on cell bounds give 0 and 1 exactly
    assert cov[1, 0, 0] == 0.5 and cov[1].sum() == 0.5
    assert cov[2].sum() == 0
    # total coverage = box area in cells
    box = torch.tensor([0.1, 0.33, 0.62, 0.9])
    area = (box[2] - box[0]) * (box[3] - box[1]) * 64
    assert torch.isclose(box_coverage(box, 8).sum(), area)


def test_intent_map_reaches_noisy_and_bin_state_tokens(tiny_config):
    """With intent_map, moving the sweep box changes the slot and bin-state tokens (not the
    RGB/item/property tokens); without it, neither changes."""
    stows = random_stows(tiny_config, [3, 3])
    for s in stows:
        s.intent[0] = 1.0                                     # sweeps
    batch = collate(stows, max_slots=tiny_config.max_slots)
    moved = collate(stows, max_slots=tiny_config.max_slots)
    moved.intent[:, 5:9] = torch.tensor([0.0, 0.0, 0.3, 0.4])
    for on in (True, False):
        torch.manual_seed(0)
        tok = StowTokenizer(tiny_config.with_(intent_map=on))
        a, b = tok.slot_tokens(batch), tok.slot_tokens(moved)
        (ca, _), (cb, _) = tok.condition_tokens(batch), tok.condition_tokens(moved)
        n_pre = (3 - 1) * tiny_config.tokens_per_slot          # stow 0's bin-state tokens
        assert torch.equal(a, b) != on  # exact: off, the box never enters: one computation
        assert torch.equal(ca[:n_pre], cb[:n_pre]) != on  # exact: as above
        assert torch.equal(ca[n_pre:ca.shape[0] // 2],  # exact: no box in these tokens
                           cb[n_pre:cb.shape[0] // 2])


def test_intent_no_sweep_embedding():
    emb = IntentEmbedder(32)
    direct = torch.tensor([[0, .1, .2, .4, .9, 0, 0, 0, 0]], dtype=torch.float32)
    other_place = torch.tensor([[0, .5, .2, .7, .9, 0, 0, 0, 0]], dtype=torch.float32)
    sweep = torch.tensor([[1, .1, .2, .4, .9, .3, .1, .8, .9]], dtype=torch.float32)
    psi_d = emb(direct)
    assert torch.allclose(psi_d - emb.place(direct[:, 1:5]), emb.no_sweep)
    assert not torch.allclose(emb(other_place), psi_d)
    assert not torch.allclose(emb(sweep), psi_d)


def test_adaln_zero_blocks_start_as_identity(tiny_config):
    dit = ForestDiT(tiny_config)
    batch = collate(random_stows(tiny_config, [2, 3]), max_slots=8)
    ctx = dit.context(batch)
    x = dit.tokenizer.noisy_tokens(batch.post, ctx.slot_tokens)
    mods = dit.modulations(torch.tensor([5, 50]), ctx.psi_intent)
    for block, kv, mod in zip(dit.blocks, ctx.kv, mods):
        assert torch.equal(block(x, mod, kv, ctx.layout), x)  # exact: zero gates add 0
    assert torch.count_nonzero(dit(batch.post, torch.tensor([5, 50]), ctx)) == 0
