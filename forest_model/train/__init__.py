# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training: the mask VAE (stage 2) and the FOREST world model (stage 3), `forest train`."""

from forest_model.train.vae_train import VAEResult, train_vae
from forest_model.train.world_train import WorldResult, train_world

__all__ = ['VAEResult', 'WorldResult', 'train_vae', 'train_world']
