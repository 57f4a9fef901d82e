# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Stow-context tokens (paper section 3.3): bin state, RGB, new item and property tokens.

Every slot latent (c x h x w) is patchified (patch p) into (h/p)(w/p) tokens carrying a 2D
sine-cosine position embedding and the learned instance embedding of its slot. Condition
tokens also carry a condition-type embedding (bin state, RGB, new item, property). The new
item's tokens carry the instance embedding of slot 0, the slot they will occupy after the
stow. With ``slot_prior`` (default) each noisy post-slot token also receives its own slot's
prior latent (channel conditioning, as in image-conditioned latent diffusion; see
world/prior.py): the paper relies on cross-attention and instance embeddings alone, which on
our CPU budget had not learned to copy undisturbed items after 500 steps (O-IoU 0.07).
These prior tokens stay as conditioning under ``residual_prior``, where the diffusion also
runs on post - prior (world/diffusion.py, world/config.py).
With ``intent_map`` (default) the placement and sweep boxes, rasterized on the latent grid,
are embedded per token and added to the noisy and bin-state tokens (world/config.py).
The pre-stow RGB is embedded by a conv patch encoder trained end to end with the DiT
(our documented alternative to a second KL autoencoder).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from forest_model.world.attention import PackedLayout
from forest_model.world.batch import StowBatch
from forest_model.world.config import WorldConfig
from forest_model.world.embeddings import PropertyEmbedder, box_coverage, sincos_2d

__all__ = ['BIN_STATE', 'CONDITION_TYPES', 'ITEM', 'PROPERTY', 'RGB', 'RGBPatchEncoder',
           'StowTokenizer', 'patchify', 'unpatchify']

#: condition-type embedding indexes
BIN_STATE, RGB, ITEM, PROPERTY = range(4)
CONDITION_TYPES = ('bin_state', 'rgb', 'new_item', 'property')


def patchify(x: torch.Tensor, p: int) -> torch.Tensor:
    """(N, c, h, w) latents -> (N, (h/p)(w/p), c*p*p) tokens."""
    n, c, h, w = x.shape
    x = x.reshape(n, c, h // p, p, w // p, p).permute(0, 2, 4, 1, 3, 5)
    return x.reshape(n, (h // p) * (w // p), c * p * p)


def unpatchify(tokens: torch.Tensor, p: int, c: int) -> torch.Tensor:
    """Inverse of patchify: (N, T, c*p*p) -> (N, c, h, w) with h = w = p * sqrt(T)."""
    n, t, _ = tokens.shape
    g = int(round(t ** 0.5))
    x = tokens.reshape(n, g, g, c, p, p).permute(0, 3, 1, 4, 2, 5)
    return x.reshape(n, c, g * p, g * p)


class RGBPatchEncoder(nn.Module):
    """(B, 3, R, R) RGB in [0, 1] -> (B, (R/P)^2, d) tokens with a conv of total stride P."""

    def __init__(self, d: int, patch: int):
        super().__init__()
        rest = patch // 4
        self.net = nn.Sequential(nn.Conv2d(3, 32, 4, 4), nn.SiLU(),
                                 nn.Conv2d(32, d, rest, rest))

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        return self.net(rgb * 2 - 1).flatten(2).transpose(1, 2)     # (B, T_rgb, d)


class StowTokenizer(nn.Module):
    """Builds the noisy post-stow tokens and the packed condition tokens of a StowBatch."""

    def __init__(self, config: WorldConfig):
        super().__init__()
        self.config = config
        d = config.width
        self.noisy_embed = nn.Linear(config.patch_dim, d)
        self.prior_embed = nn.Linear(config.patch_dim, d) if config.slot_prior else None
        self.latent_embed = nn.Linear(config.patch_dim, d)   # pre-stow slots and new item
        #: placement + sweep box coverage maps, patchified like a latent (2 channels).
        self.intent_map_embed = (nn.Linear(2 * config.patch ** 2, d) if config.intent_map
                                 else None)
        grid = config.latent_size // config.patch
        self.register_buffer('pos', sincos_2d(d, grid), persistent=False)      # (T, d)
        rgb_grid = config.resolution // config.rgb_patch
        self.register_buffer('rgb_pos', sincos_2d(d, rgb_grid), persistent=False)
        self.instance = nn.Embedding(config.max_slots, d)
        self.condition_type = nn.Embedding(len(CONDITION_TYPES), d)
        self.rgb = RGBPatchEncoder(d, config.rgb_patch) if config.use_rgb else None
        self.props = PropertyEmbedder(d) if config.use_props else None
        self.norm = nn.LayerNorm(d)
        for emb in (self.instance, self.condition_type):
            nn.init.normal_(emb.weight, std=0.02)

    def slot_tokens(self, batch: StowBatch, spatial: torch.Tensor | None = None
                    ) -> torch.Tensor:
        """The step-independent part of the noisy tokens -> (sum S, T, d).

        Position + instance embedding of each post slot and, with config.slot_prior, the
        embedded prior latent of the slot (world/prior.py): its pre-stow latent, and for the
        new item's slot 0 the copy-paste+gravity placement (zeros when the batch has none).
        """
        tok = self.pos + self.instance(batch.post_ids)[:, None, :]         # (sum S, T, d)
        if spatial is None:
            spatial = self.spatial_tokens(batch)
        if spatial is not None:
            counts = torch.tensor(batch.n_slots, device=tok.device)
            tok = tok + spatial.repeat_interleave(counts, dim=0)
        if self.prior_embed is not None:
            prior = batch.slot_prior()                                    # (sum S, c, h, w)
            tok = tok + self.prior_embed(patchify(prior, self.config.patch))
        return tok

    def spatial_tokens(self, batch: StowBatch) -> torch.Tensor | None:
        """(B, T, d) per-position conditioning added to the noisy and bin-state tokens: the
        embedded placement/sweep box coverage (config.intent_map); None when it is off."""
        if self.intent_map_embed is None:
            return None
        boxes = batch.intent[:, 1:9].unflatten(1, (2, 4))                 # (B, 2, 4)
        maps = box_coverage(boxes, self.config.latent_size)               # (B, 2, h, w)
        return self.intent_map_embed(patchify(maps, self.config.patch))

    def noisy_tokens(self, x_t: torch.Tensor, slot_tokens: torch.Tensor) -> torch.Tensor:
        """(sum S, c, h, w) noisy post latents + slot_tokens -> (sum S * T, d) tokens."""
        tok = self.noisy_embed(patchify(x_t, self.config.patch))          # (sum S, T, d)
        return (tok + slot_tokens).flatten(0, 1)

    def condition_tokens(self, batch: StowBatch, spatial: torch.Tensor | None = None
                         ) -> tuple[torch.Tensor, list[int]]:
        """Condition tokens packed stow by stow -> ((Nk, d), tokens per stow).

        :param spatial: spatial_tokens(batch), when already computed.
        """
        cfg = self.config
        b = batch.size
        t = cfg.tokens_per_slot
        dev = batch.item.device
        stow = torch.arange(b, device=dev)
        pieces, segs = [], []
        ctype = self.condition_type.weight                                 # (4, d)
        # bin state: pre-existing slots 1..S-1
        pre_counts = torch.tensor([s - 1 for s in batch.n_slots], device=dev)
        if batch.pre.shape[0]:
            pre = self.latent_embed(patchify(batch.pre, cfg.patch))      # (Np, T, d)
            pre = pre + self.pos + self.instance(batch.pre_ids)[:, None] + ctype[BIN_STATE]
            if spatial is None:
                spatial = self.spatial_tokens(batch)
            if spatial is not None:
                pre = pre + spatial.repeat_interleave(pre_counts, dim=0)
            pieces.append(pre.flatten(0, 1))
            segs.append(torch.repeat_interleave(stow, pre_counts * t))
        if self.rgb is not None:
            rgb = self.rgb(batch.rgb) + self.rgb_pos + ctype[RGB]          # (B, T_rgb, d)
            pieces.append(rgb.flatten(0, 1))
            segs.append(stow.repeat_interleave(rgb.shape[1]))
        item = self.latent_embed(patchify(batch.item, cfg.patch))        # (B, T, d)
        item = item + self.pos + self.instance.weight[0] + ctype[ITEM]
        pieces.append(item.flatten(0, 1))
        segs.append(stow.repeat_interleave(t))
        if self.props is not None:
            pieces.append(self.props(batch.props) + ctype[PROPERTY])        # (B, d)
            segs.append(stow)
        tokens = torch.cat(pieces)                                         # (Nk, d) unordered
        seg = torch.cat(segs)
        order = torch.argsort(seg, stable=True)                            # stow-major
        per_stow = torch.bincount(seg, minlength=b).tolist()
        return self.norm(tokens[order]), per_stow

    def layout(self, n_slots: Sequence[int], kv_lens: Sequence[int], mode: str = 'grouped',
               repeats: int = 1) -> PackedLayout:
        """Layout of the cross-attention and the modulations: with repeats > 1 (the samples
        of a stow, adjacent) the noisy tokens of all copies of a stow form one query
        sequence against that stow's condition tokens, computed once."""
        t = self.config.tokens_per_slot
        return PackedLayout.build([repeats * s * t for s in n_slots], kv_lens, mode,
                                  device=self.pos.device)

    def self_layout(self, n_slots: Sequence[int], mode: str = 'grouped', repeats: int = 1
                    ) -> PackedLayout:
        """Layout of the self-attention: every copy of a stow attends to itself alone."""
        t = self.config.tokens_per_slot
        q = [s * t for s in n_slots for _ in range(repeats)]
        return PackedLayout.build(q, q, mode, device=self.pos.device)
