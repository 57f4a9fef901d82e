# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Embedders: the OpenCV descriptor's light robustness, DINOv2's local-only weights."""

import numpy as np
import pytest
import torch

from forest_model.errors import CheckpointError, ConfigError
from forest_model.stage1 import DinoV2Embedder, OpenCVDescriptor, make_embedder, masks_from_labels
from forest_model.stage1.dinov2 import vit_small_14
from forest_model.stage1.embed import DINOV2_ENV

from .stage1_scenes import BLUE, GREEN, YELLOW, render


def test_opencv_descriptor_is_normalized_and_light_robust():
    items = [(10, 20, 40, 60, GREEN), (70, 20, 40, 60, BLUE), (130, 20, 40, 60, YELLOW)]
    rgb, labels = render(items, seed=0)
    dark, _ = render(items, seed=3, gain=0.75)
    emb = OpenCVDescriptor().embed(rgb, masks_from_labels(labels))
    emb_dark = OpenCVDescriptor().embed(dark, masks_from_labels(labels))
    assert emb.shape == (3, OpenCVDescriptor().dim) and emb.dtype == np.float32
    assert np.allclose(np.linalg.norm(emb, axis=1), 1, atol=1e-5)
    sim = emb @ emb_dark.T  # (3, 3): same item under a 25 % darker light on the diagonal
    assert np.all(np.diag(sim) > 0.9)
    assert np.all(np.diag(sim) > sim.max(axis=1, where=~np.eye(3, dtype=bool), initial=-1))
    assert OpenCVDescriptor().embed(rgb, np.zeros((0, *labels.shape), bool)).shape[0] == 0


def test_dinov2_absent_weights_names_the_path(tmp_path, monkeypatch):
    missing = tmp_path / 'nowhere' / 'dinov2_vits14_pretrain.pth'
    monkeypatch.setenv(DINOV2_ENV, str(missing))
    with pytest.raises(CheckpointError, match=str(missing)):
        DinoV2Embedder()
    with pytest.raises(CheckpointError, match='never downloaded'):
        make_embedder('dinov2')
    with pytest.raises(ConfigError, match='embedder'):
        make_embedder('clip')


def test_dinov2_loads_a_state_dict_from_disk(tmp_path, monkeypatch):
    torch.manual_seed(0)
    path = tmp_path / 'vits14.pth'
    torch.save(vit_small_14().state_dict(), path)  # DINOv2 parameter names and shapes
    monkeypatch.setenv(DINOV2_ENV, str(path))
    torch.set_num_threads(2)
    embedder = DinoV2Embedder(input_size=56)
    rgb, labels = render([(10, 20, 40, 60, GREEN), (70, 20, 40, 60, BLUE)])
    emb = embedder.embed(rgb, masks_from_labels(labels))
    assert emb.shape == (2, 384) and np.allclose(np.linalg.norm(emb, axis=1), 1, atol=1e-5)
    bad = tmp_path / 'bad.pth'
    torch.save({'weight': torch.zeros(2)}, bad)
    with pytest.raises(CheckpointError, match='not a DINOv2'):
        DinoV2Embedder(bad)
