# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Sine-cosine features and the global conditioning embeddings Psi_t, Psi_place, Psi_push."""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = [
    'IntentEmbedder',
    'PropertyEmbedder',
    'TimestepEmbedder',
    'box_coverage',
    'sincos_2d',
    'sincos_features',
]


def sincos_features(x: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Map scalars (...) to dim-dimensional sine-cosine features (..., dim) (as DiT)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32,
                                                           device=x.device) / half)
    args = x.float().unsqueeze(-1) * freqs                      # (..., half)
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)  # (..., dim)


def sincos_2d(dim: int, grid: int) -> torch.Tensor:
    """2D sine-cosine position embedding of a grid x grid patch layout -> (grid*grid, dim)."""
    ys, xs = torch.meshgrid(torch.arange(grid), torch.arange(grid), indexing='ij')
    emb_y = sincos_features(ys.flatten().float(), dim // 2)     # (G*G, dim/2)
    emb_x = sincos_features(xs.flatten().float(), dim // 2)
    return torch.cat([emb_y, emb_x], dim=-1)                    # (G*G, dim)


def box_coverage(boxes: torch.Tensor, grid: int) -> torch.Tensor:
    """Fraction of each cell of a grid x grid raster that boxes cover.

    :param boxes: (..., 4) x1, y1, x2, y2 in normalized bin coordinates (x to the right,
        y down, as the masks' columns and rows); an empty box covers nothing.
    :returns: (..., grid, grid) in [0, 1], rows first.
    """
    edges = torch.arange(grid + 1, dtype=boxes.dtype, device=boxes.device) / grid
    lo, hi = edges[:-1], edges[1:]                                   # (G,)

    def overlap(a, b):                                               # (...,) -> (..., G)
        return ((torch.minimum(b[..., None], hi) - torch.maximum(a[..., None], lo))
                .clamp(min=0) * grid)

    ox = overlap(boxes[..., 0], boxes[..., 2])
    oy = overlap(boxes[..., 1], boxes[..., 3])
    return oy[..., :, None] * ox[..., None, :]


def _mlp(d_in: int, d: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d), nn.SiLU(), nn.Linear(d, d))


class TimestepEmbedder(nn.Module):
    """Psi_t: diffusion timestep -> sine-cosine feature -> 2-layer MLP."""

    def __init__(self, d: int, freq_dim: int = 256):
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = _mlp(freq_dim, d)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.mlp(sincos_features(t, self.freq_dim))      # (B,) -> (B, d)


class BoxEmbedder(nn.Module):
    """One box (x1, y1, x2, y2): each coordinate to a d/4 sine-cosine feature, concat, MLP."""

    #: normalized coordinates in [0, 1] are stretched so the features resolve ~1/1000.
    coord_scale = 1000.0

    def __init__(self, d: int):
        super().__init__()
        self.d = d
        self.mlp = _mlp(d, d)

    def forward(self, box: torch.Tensor) -> torch.Tensor:
        feats = sincos_features(box * self.coord_scale, self.d // 4)  # (B, 4, d/4)
        return self.mlp(feats.flatten(1))                             # (B, d)


class IntentEmbedder(nn.Module):
    """Psi_place + Psi_push from the 9-vector [mode, place box, sweep box].

    A learned "no sweep" embedding stands in for Psi_push on direct inserts. Both branches
    are always evaluated (and selected per stow), so every parameter takes part in every
    step, as DDP requires.
    """

    def __init__(self, d: int):
        super().__init__()
        self.place = BoxEmbedder(d)
        self.push = BoxEmbedder(d)
        self.no_sweep = nn.Parameter(torch.zeros(d))
        nn.init.normal_(self.no_sweep, std=0.02)

    def forward(self, intent: torch.Tensor) -> torch.Tensor:
        psi_place = self.place(intent[:, 1:5])                  # (B, d)
        psi_push = self.push(intent[:, 5:9])                    # (B, d)
        sweep = (intent[:, :1] > 0.5)                           # (B, 1)
        psi_push = torch.where(sweep, psi_push, self.no_sweep.expand_as(psi_push))
        return psi_place + psi_push                             # (B, d)


class PropertyEmbedder(nn.Module):
    """The property token: 6-bit multi-hot -> 2-layer MLP."""

    def __init__(self, d: int, n_props: int = 6):
        super().__init__()
        self.mlp = _mlp(n_props, d)

    def forward(self, props: torch.Tensor) -> torch.Tensor:
        return self.mlp(props.float())                          # (B, 6) -> (B, d)
