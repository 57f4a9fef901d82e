# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Packed attention: the output of a packed batch equals the per-stow outputs."""

import pytest
import torch

from forest_model.world.batch import collate
from forest_model.world.dit import ForestDiT

from .world_fixtures import perturb, random_stows


@pytest.mark.parametrize('mode', ['grouped', 'mask', 'loop'])
def test_packed_equals_per_stow(tiny_config, mode):
    torch.manual_seed(0)
    dit = ForestDiT(tiny_config).eval()
    perturb(dit)
    stows = random_stows(tiny_config, [4, 2, 4, 1, 6], seed=1)
    stows[3].intent[0] = 1.0                                   # one sweep among them
    stows[3].intent[5:] = [0.2, 0.1, 0.6, 0.9]
    ts = torch.tensor([10, 70, 30, 99, 0])
    batch = collate(stows, max_slots=tiny_config.max_slots)
    t_sorted = ts[list(batch.order)]
    with torch.no_grad():
        packed = dit(batch.post, t_sorted, dit.context(batch, mode))
        parts = torch.split(packed, list(batch.n_slots))
        assert torch.count_nonzero(packed) > 0
        for j, i in enumerate(batch.order):
            alone = collate([stows[i]], max_slots=tiny_config.max_slots)
            ref = dit(alone.post, ts[i:i + 1], dit.context(alone, 'loop'))
            torch.testing.assert_close(parts[j], ref, atol=2e-5, rtol=1e-4)
