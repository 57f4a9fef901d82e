# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Evaluation tests share a 2-core machine: one torch thread; a tiny untrained engine."""

import pytest
import torch

from forest_model.online.engine import ForesightEngine
from forest_model.world.config import WorldConfig
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.vae import MaskVAE


@pytest.fixture(autouse=True, scope='session')
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope='module')
def engine():
    """A tiny untrained world model behind a ForesightEngine (32 px, one DiT block)."""
    cfg = WorldConfig(resolution=32, vae_widths=(4, 8, 8), patch=2, rgb_patch=16, width=32,
                      depth=1, heads=2, diffusion_steps=50)
    torch.manual_seed(0)
    return ForesightEngine(WorldModel(cfg, ForestDiT(cfg), MaskVAE(cfg.vae)))


@pytest.fixture(scope='module')
def tiny_checkpoint(engine, tmp_path_factory):
    """The tiny engine's world model as a checkpoint file (what `forest eval` loads)."""
    from forest_model.world.checkpoint import FORMAT_WORLD, VERSION, save_checkpoint

    model = engine.model
    path = tmp_path_factory.mktemp('tiny') / 'tiny.pt'
    save_checkpoint({'format': FORMAT_WORLD, 'version': VERSION,
                     'config': model.config.to_dict(), 'sampling': model.sampling.to_dict(),
                     'ema': model.dit.state_dict(), 'vae': model.vae.state_dict(),
                     'step': 1}, path)
    return path
