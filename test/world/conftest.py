# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Fixtures of the world-model tests: a tiny config and random latent stows."""

import pytest

from forest_model.world.config import WorldConfig


@pytest.fixture
def tiny_config() -> WorldConfig:
    return WorldConfig(name='tiny', resolution=32, vae_widths=(8, 16, 16), patch=2,
                       rgb_patch=8, width=32, depth=2, heads=2, max_slots=8,
                       diffusion_steps=100)
