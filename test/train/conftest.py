# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Fixtures of the training tests: a tiny config, one intra-op thread."""

import pytest

from forest_model.world.config import WorldConfig


@pytest.fixture(scope='session')
def tiny_config() -> WorldConfig:
    """Frozen, so one instance serves every test (and module-scoped fixtures)."""
    return WorldConfig(name='tiny', resolution=16, vae_widths=(16, 32, 64), patch=2,
                       rgb_patch=8, width=64, depth=2, heads=2, max_slots=8,
                       diffusion_steps=100)


@pytest.fixture(autouse=True)
def one_thread():
    """One intra-op thread: on a shared 2-core machine two threads spin and run ~10x slower."""
    import torch
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
