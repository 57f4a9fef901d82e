# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The FOREST world model: mask VAE, stow-context tokens, DiT denoiser, latent diffusion."""

from forest_model.world.config import PRESETS, VARIANTS, WorldConfig
from forest_model.world.model import Prediction, WorldModel

__all__ = ['PRESETS', 'Prediction', 'VARIANTS', 'WorldConfig', 'WorldModel']
