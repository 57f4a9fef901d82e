# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Helpers of the world-model tests: random latent stows, parameter perturbation."""

import numpy as np
import torch

from forest_model.world.batch import LatentStow
from forest_model.world.config import WorldConfig


def random_stows(config: WorldConfig, slot_counts, seed: int = 0, sweep: bool = False):
    rng = np.random.default_rng(seed)
    c, h, r = config.latent_channels, config.latent_size, config.resolution
    out = []
    for n in slot_counts:
        intent = np.array([1.0 if sweep else 0.0, 0.1, 0.2, 0.4, 0.9,
                           *([0.3, 0.1, 0.8, 0.9] if sweep else [0, 0, 0, 0])], np.float32)
        out.append(LatentStow(
            pre=rng.standard_normal((n - 1, c, h, h)).astype(np.float32),
            item=rng.standard_normal((c, h, h)).astype(np.float32),
            rgb=rng.integers(0, 256, (r, r, 3), dtype=np.uint8),
            props=rng.integers(0, 2, 6).astype(np.float32),
            intent=intent,
            post=rng.standard_normal((n, c, h, h)).astype(np.float32)))
    return out


def perturb(module: torch.nn.Module, seed: int = 0, std: float = 0.05) -> None:
    """Move every parameter off its (partly zero) initialization."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(torch.randn(p.shape, generator=g) * std)
