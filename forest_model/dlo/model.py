# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The DLO network and its inputs: frozen-encoded examples, padding, the token fusion net."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F
from tqdm import tqdm

from forest_model.dlo.encoders import MaskEncoder, rgb_tokens
from forest_model.errors import InvalidInputError
from forest_model.stage1.sample import Sample

__all__ = [
    'DloConfig',
    'DloInputs',
    'DloNet',
    'collate_inputs',
    'encode_candidates',
    'encode_inputs',
    'encode_samples',
]

#: Token roles inside a mask stream: the union of the stream, the new item, a pre-existing item.
ROLE_UNION, ROLE_NEW, ROLE_OLD = 0, 1, 2


@dataclass(frozen=True)
class DloConfig:
    """Sizes of the DLO predictor (small: it trains on a 2-core CPU in minutes)."""

    resolution: int = 64
    feature_dim: int = 256  # frozen mask-encoder output size per mask
    d_model: int = 64
    n_heads: int = 4
    depth: int = 2
    mlp_ratio: int = 2
    encoder: str = 'pool'  # 'pool' or 'vae'
    #: side in pixels of one RGB cell (one token per cell).
    rgb_cell: int = 16
    dropout: float = 0.1

    @property
    def rgb_grid(self) -> int:
        return self.resolution // self.rgb_cell


# --- inputs --------------------------------------------------------------------------------


@dataclass
class DloInputs:
    """Frozen-encoded inputs of one example."""

    rgb: np.ndarray  # (G*G, 6)
    pre: np.ndarray  # (N_pre + 1, F): union, then the pre-existing items
    pre_roles: np.ndarray  # (N_pre + 1,) int64
    post: np.ndarray  # (S + 1, F): union, new item, pre-existing items
    post_roles: np.ndarray  # (S + 1,) int64


def _check_inputs(pre_rgb: np.ndarray, pre_slots: np.ndarray, post_slots: np.ndarray,
                  resolution: int) -> None:
    r = resolution
    if pre_rgb.shape != (r, r, 3) or pre_rgb.dtype != np.uint8:
        raise InvalidInputError(f'pre_rgb: expected ({r}, {r}, 3) uint8, got '
                                f'{pre_rgb.shape} {pre_rgb.dtype}')
    for name, slots in (('pre_slots', pre_slots), ('post_slots', post_slots)):
        if slots.ndim != 3 or slots.shape[1:] != (r, r) or slots.shape[0] < 1:
            raise InvalidInputError(f'{name}: expected (S, {r}, {r}), got {slots.shape}')
    if pre_slots.shape[0] != post_slots.shape[0]:
        raise InvalidInputError(f'post_slots: {post_slots.shape[0]} slots, pre_slots has '
                                f'{pre_slots.shape[0]}')


def encode_inputs(encoder: MaskEncoder, cfg: DloConfig, pre_rgb: np.ndarray,
                  pre_slots: np.ndarray, post_slots: np.ndarray) -> DloInputs:
    """Run the frozen backbones on one example (slot 0 = new item, empty before the stow)."""
    return encode_candidates(encoder, cfg, pre_rgb, pre_slots, [post_slots])[0]


def encode_candidates(encoder: MaskEncoder, cfg: DloConfig, pre_rgb: np.ndarray,
                      pre_slots: np.ndarray, posts: Sequence[np.ndarray]) -> list[DloInputs]:
    """encode_inputs for several candidate post states of one pre-stow state: the pre-stow
    features once, every mask in one encoder call."""
    pre_slots = np.asarray(pre_slots, dtype=bool)
    posts = [np.asarray(p, dtype=bool) for p in posts]
    for post in posts:
        _check_inputs(np.asarray(pre_rgb), pre_slots, post, cfg.resolution)
    pre_masks = np.concatenate([pre_slots.any(axis=0)[None], pre_slots[1:]])  # (N_pre+1, R, R)
    post_masks = [np.concatenate([p.any(axis=0)[None], p]) for p in posts]   # (S+1, R, R)
    feats = encoder(np.concatenate([pre_masks, *post_masks]))
    n_pre = pre_masks.shape[0]
    s = pre_slots.shape[0]
    rgb = rgb_tokens(np.asarray(pre_rgb), cfg.rgb_grid)
    pre_roles = np.array([ROLE_UNION] + [ROLE_OLD] * (n_pre - 1), dtype=np.int64)
    post_roles = np.array([ROLE_UNION, ROLE_NEW] + [ROLE_OLD] * (s - 1), dtype=np.int64)
    return [DloInputs(rgb=rgb, pre=feats[:n_pre], pre_roles=pre_roles,
                      post=feats[n_pre + i * (s + 1):n_pre + (i + 1) * (s + 1)],
                      post_roles=post_roles) for i in range(len(posts))]


def encode_samples(samples: Sequence[Sample], encoder: MaskEncoder, cfg: DloConfig,
                   post: Sequence[np.ndarray] | None = None, *,
                   progress: bool = False) -> list[DloInputs]:
    """Frozen-encode samples; ``post`` replaces their ground-truth post slots when given."""
    posts = [s.post_slots for s in samples] if post is None else post
    it = zip(samples, posts)
    if progress:
        it = tqdm(it, total=len(samples), desc='dlo encode', unit='ev', leave=False)
    return [encode_inputs(encoder, cfg, s.pre_rgb, s.pre_slots, p) for s, p in it]


def collate_inputs(batch: Sequence[DloInputs]) -> dict[str, torch.Tensor]:
    """Pad a list of examples into tensors with validity masks."""
    def pad(arrays, roles):
        n = max(a.shape[0] for a in arrays)
        feats = np.zeros((len(arrays), n, arrays[0].shape[1]), dtype=np.float32)
        role = np.zeros((len(arrays), n), dtype=np.int64)
        valid = np.zeros((len(arrays), n), dtype=bool)
        for i, (a, r) in enumerate(zip(arrays, roles)):
            feats[i, :len(a)], role[i, :len(a)], valid[i, :len(a)] = a, r, True
        return torch.from_numpy(feats), torch.from_numpy(role), torch.from_numpy(valid)

    pre, pre_role, pre_valid = pad([b.pre for b in batch], [b.pre_roles for b in batch])
    post, post_role, post_valid = pad([b.post for b in batch], [b.post_roles for b in batch])
    return {'rgb': torch.from_numpy(np.stack([b.rgb for b in batch])),
            'pre': pre, 'pre_role': pre_role, 'pre_valid': pre_valid,
            'post': post, 'post_role': post_role, 'post_valid': post_valid}


# --- the network ---------------------------------------------------------------------------


class Block(nn.Module):
    """Pre-LN transformer block: self-attention over all tokens, then an MLP."""

    def __init__(self, cfg: DloConfig):
        super().__init__()
        d = cfg.d_model
        self.n_heads = cfg.n_heads
        self.norm1 = nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.norm2 = nn.LayerNorm(d)
        self.mlp = nn.Sequential(nn.Linear(d, cfg.mlp_ratio * d), nn.GELU(),
                                 nn.Linear(cfg.mlp_ratio * d, d))
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, n, 3, self.n_heads, d // self.n_heads) \
            .permute(2, 0, 3, 1, 4)  # each (B, H, N, d/H)
        mask = valid[:, None, None, :]  # (B, 1, 1, N): attend to real tokens only
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (B, H, N, d/H)
        x = x + self.drop(self.proj(att.transpose(1, 2).reshape(b, n, d)))
        return x + self.drop(self.mlp(self.norm2(x)))


class DloNet(nn.Module):
    """Token fusion network on frozen features; outputs DLO / bin width."""

    def __init__(self, cfg: DloConfig):
        super().__init__()
        d = cfg.d_model
        self.cfg = cfg
        self.rgb_proj = nn.Linear(6, d)
        self.rgb_pos = nn.Parameter(torch.zeros(cfg.rgb_grid ** 2, d))
        self.mask_norm = nn.LayerNorm(cfg.feature_dim)
        self.mask_proj = nn.Linear(cfg.feature_dim, d)
        self.type_embed = nn.Parameter(torch.zeros(3, d))  # RGB, pre masks, post masks
        self.role_embed = nn.Embedding(3, d)
        self.cls = nn.Parameter(torch.zeros(1, 1, d))
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.depth))
        self.head = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, d), nn.GELU(), nn.Linear(d, 1))
        nn.init.normal_(self.rgb_pos, std=0.02)
        nn.init.normal_(self.type_embed, std=0.02)
        nn.init.normal_(self.cls, std=0.02)

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        rgb = self.rgb_proj(batch['rgb']) + self.rgb_pos + self.type_embed[0]  # (B, G*G, d)
        pre = (self.mask_proj(self.mask_norm(batch['pre'])) + self.type_embed[1]
               + self.role_embed(batch['pre_role']))  # (B, P, d)
        post = (self.mask_proj(self.mask_norm(batch['post'])) + self.type_embed[2]
                + self.role_embed(batch['post_role']))  # (B, Q, d)
        b = rgb.shape[0]
        x = torch.cat([self.cls.expand(b, -1, -1), rgb, pre, post], dim=1)  # (B, L, d)
        ones = torch.ones(b, 1 + rgb.shape[1], dtype=torch.bool, device=x.device)
        valid = torch.cat([ones, batch['pre_valid'], batch['post_valid']], dim=1)  # (B, L)
        for block in self.blocks:
            x = block(x, valid)
        return self.head(x[:, 0]).squeeze(-1)  # (B,)
