# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Frozen backbones of the DLO predictor: mask encoders (area pooling, the mask VAE's
encoder) and the parameter-free RGB cell statistics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from forest_model.errors import InvalidInputError
from forest_model.world.vae import load_vae

__all__ = [
    'MaskEncoder',
    'PoolMaskEncoder',
    'VaeMaskEncoder',
    'load_vae_encoder',
    'rgb_tokens',
]


class MaskEncoder:
    """A frozen mask backbone: (N, R, R) bool -> (N, feature_dim) float32."""

    kind = 'base'
    feature_dim = 0

    def __call__(self, masks: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def state(self) -> dict:
        """Plain-data state stored in the DLO checkpoint to rebuild this encoder."""
        return {}


class PoolMaskEncoder(MaskEncoder):
    """Parameter-free: each mask area-averaged to a ``grid`` x ``grid`` occupancy map."""

    kind = 'pool'

    def __init__(self, resolution: int, grid: int = 16):
        if resolution % grid:
            raise InvalidInputError(f'resolution: {resolution} not divisible by grid {grid}')
        self.resolution, self.grid = resolution, grid
        self.feature_dim = grid * grid

    def __call__(self, masks: np.ndarray) -> np.ndarray:
        n, r = masks.shape[0], self.resolution
        k = r // self.grid
        cells = masks.reshape(n, self.grid, k, self.grid, k).astype(np.float32)
        return cells.mean(axis=(2, 4)).reshape(n, -1)  # (N, G*G)


class VaeMaskEncoder(MaskEncoder):
    """The frozen encoder of our mask VAE (forest_model.world.vae.MaskVAE): its normalized
    posterior mean (N, c, R/8, R/8), flattened."""

    kind = 'vae'

    def __init__(self, vae: nn.Module, resolution: int):
        self.vae = vae.eval()
        for p in self.vae.parameters():
            p.requires_grad_(False)
        self.resolution = resolution
        self.feature_dim = int(self.vae.encode(torch.zeros(1, resolution, resolution)).numel())

    @torch.no_grad()
    def __call__(self, masks: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(masks, dtype=np.float32))  # (N, R, R)
        return np.concatenate([self.vae.encode(x[i:i + 256]).flatten(1).numpy()
                               for i in range(0, len(x), 256)]).astype(np.float32)


def load_vae_encoder(path: str | Path, resolution: int) -> tuple[VaeMaskEncoder, dict]:
    """The frozen encoder of the mask VAE in a `forest train --stage vae` (or world)
    checkpoint (world.vae.load_vae).

    :returns: the frozen encoder and the plain state stored in the DLO checkpoint.
    """
    vae, state = load_vae(path)
    return VaeMaskEncoder(vae, resolution), state


def rgb_tokens(pre_rgb: np.ndarray, grid: int) -> np.ndarray:
    """Frozen RGB encoder: per-cell channel mean and std on a grid x grid split, in [0, 1].

    :param pre_rgb: (R, R, 3) uint8.
    :returns: (grid * grid, 6) float32.
    """
    r = pre_rgb.shape[0]
    k = r // grid
    x = pre_rgb.astype(np.float32).reshape(grid, k, grid, k, 3) / 255.0
    mean = x.mean(axis=(1, 3))  # (G, G, 3)
    std = x.std(axis=(1, 3))  # (G, G, 3)
    return np.concatenate([mean, std], axis=-1).reshape(grid * grid, 6)
