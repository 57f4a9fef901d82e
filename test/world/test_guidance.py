# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Classifier-free guidance: the null condition, the guided combination, its settings."""

import pytest
import torch

from forest_model.errors import ConfigError
from forest_model.world.batch import collate
from forest_model.world.sampling import SamplingConfig

from .test_model import INTENTS, _inputs
from .test_model import model as model  # noqa: F401  (the fixture)
from .world_fixtures import random_stows


def test_null_condition_zeroes_only_the_dropped_stows(tiny_config):
    batch = collate(random_stows(tiny_config, (2, 3, 4), sweep=True),
                    max_slots=tiny_config.max_slots)
    drop = torch.tensor([False, True, False])
    null = batch.without_condition(drop)
    for name in ('intent', 'rgb', 'props'):
        before, after = getattr(batch, name), getattr(null, name)
        assert float(after[1].abs().max()) == 0.0, name
        torch.testing.assert_close(after[[0, 2]], before[[0, 2]], rtol=0, atol=0)
    for name in ('pre', 'item', 'prior0', 'post'):  # the slots themselves stay
        a, b = getattr(batch, name), getattr(null, name)
        assert (a is None and b is None) or torch.equal(a, b), name
    assert float(batch.without_condition().intent.abs().max()) == 0.0


def test_guidance_combines_the_conditional_and_the_null_branch(model):  # noqa: F811
    """w = 0 samples the null condition itself, w = 1 is unguided, w = 3 is neither; each
    mode uses its own scale."""
    pre, rgb, item, props = _inputs()
    batch = collate(model.encode(pre, rgb, item, props, INTENTS), max_slots=model.max_slots)

    def run(batch, direct=1.0, sweep=1.0):
        sampling = SamplingConfig(steps=6, direct_guidance=direct, sweep_guidance=sweep)
        return model.sample_latents(batch, torch.Generator().manual_seed(5), sampling)

    cond, null = run(batch), run(batch.without_condition())
    close = {'atol': 1e-4, 'rtol': 1e-4}  # one pass vs the same pass inside the combination
    torch.testing.assert_close(run(batch, 0.0, 0.0), null, **close)
    assert float((cond - null).abs().max()) > 1e-3
    strong = run(batch, 3.0, 3.0)
    assert float((strong - cond).abs().max()) > 1e-3
    # Per mode: guiding only sweeps leaves the direct stow's latents as they were.
    split = list(batch.n_slots)
    direct = batch.order.index(0)
    sweep_only = torch.split(run(batch, 1.0, 3.0), split)
    torch.testing.assert_close(sweep_only[direct], torch.split(cond, split)[direct], **close)
    torch.testing.assert_close(sweep_only[1 - direct], torch.split(strong, split)[1 - direct],
                               **close)


def test_guidance_settings_are_validated_and_described():
    assert not SamplingConfig().guided and SamplingConfig().guidance == (1.0, 1.0)
    s = SamplingConfig(sweep_guidance=2.5)
    assert s.guided and s.guidance == (1.0, 2.5)
    assert 'guidance direct 1 / sweep 2.5' in s.describe()
    assert 'guidance' not in SamplingConfig().describe()
    assert SamplingConfig.from_dict(s.to_dict()) == s
    for bad in (-0.1, 21.0):
        with pytest.raises(ConfigError, match='direct_guidance'):
            SamplingConfig(direct_guidance=bad)
