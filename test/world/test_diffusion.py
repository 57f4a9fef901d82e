# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One float64 schedule; DDIM and DDPM samplers on its respacing; seeded sampling."""

import math

import numpy as np
import pytest
import torch

from forest_model.world.diffusion import DiffusionSchedule, Sampler


@pytest.mark.parametrize('kind', ['cosine', 'linear'])
def test_schedule_float64_monotone(kind):
    s = DiffusionSchedule(1000, kind)
    assert s.alphas_cumprod.dtype == np.float64 and s.betas.dtype == np.float64
    assert np.all(np.diff(s.alphas_cumprod) < 0)
    assert s.alphas_cumprod[0] > 0.99 and s.alphas_cumprod[-1] < 1e-2


def test_add_noise_closed_form():
    s = DiffusionSchedule(1000)
    x0, eps = torch.randn(3, 4, 2, 2), torch.randn(3, 4, 2, 2)
    t = torch.tensor([0, 500, 999])
    xt = s.add_noise(x0, eps, t)
    a = s.alphas_cumprod[500]
    torch.testing.assert_close(xt[1], math.sqrt(a) * x0[1] + math.sqrt(1 - a) * eps[1])


def test_set_timesteps_respacing():
    sampler = Sampler(DiffusionSchedule(1000))
    sampler.set_timesteps(50)
    assert len(sampler.timesteps) == 50
    assert sampler.timesteps[0] == 999 and sampler.timesteps[-1] == 0
    assert all(a > b for a, b in zip(sampler.timesteps, sampler.timesteps[1:]))


@pytest.mark.parametrize('prediction', ['epsilon', 'v'])
@pytest.mark.parametrize('kind,steps', [('ddim', 10), ('ddpm', 1000)])
def test_oracle_denoiser_recovers_x0(kind, steps, prediction):
    """With the true epsilon (or v) as the model output, both samplers land on x0."""
    s = DiffusionSchedule(1000)
    x0 = torch.randn(2, 4, 4, 4, dtype=torch.float64)
    sampler = Sampler(s, kind, prediction=prediction)
    sampler.set_timesteps(steps)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(x0.shape, generator=g, dtype=torch.float64)
    for i, t in enumerate(sampler.timesteps):
        a = s.alphas_cumprod[t]
        eps = (x - math.sqrt(a) * x0) / math.sqrt(1 - a)          # the ideal denoiser
        out = eps if prediction == 'epsilon' else math.sqrt(a) * eps - math.sqrt(1 - a) * x0
        x = sampler.step(out, i, x, generator=g).prev_sample
    torch.testing.assert_close(x, x0, atol=1e-6, rtol=1e-6)


def test_v_target_round_trips_to_epsilon():
    s = DiffusionSchedule(1000, 'linear')
    x0 = torch.randn(3, 4, 2, 2, dtype=torch.float64)
    eps = torch.randn(3, 4, 2, 2, dtype=torch.float64)
    t = torch.tensor([0, 400, 999])
    xt = s.add_noise(x0, eps, t)
    v = s.target(x0, eps, t, 'v')
    assert torch.equal(s.target(x0, eps, t, 'epsilon'), eps)
    for row, tt in enumerate(t.tolist()):
        back = s.epsilon(v[row], xt[row], float(s.alphas_cumprod[tt]), 'v')
        torch.testing.assert_close(back, eps[row], atol=1e-9, rtol=1e-9)


@pytest.mark.parametrize('prediction', ['epsilon', 'v'])
def test_min_snr_weights_cap_the_x0_weight(prediction):
    """w(t) times the x_0 weight of the plain loss (SNR for epsilon, SNR + 1 for v) is
    min(SNR, gamma); gamma = 0 is the uniform MSE."""
    s = DiffusionSchedule(1000, 'linear')
    t = torch.arange(0, 1000, 37)
    snr = s.snr(t).double()
    w = s.loss_weight(t, prediction, 'min_snr', 5.0).double()
    plain = snr if prediction == 'epsilon' else snr + 1
    torch.testing.assert_close(w * plain, snr.clamp(max=5.0), atol=1e-5, rtol=1e-5)
    assert s.loss_weight(t, prediction, 'uniform') is None
    if prediction == 'v':                                      # x0: flat in x_0 terms
        torch.testing.assert_close(s.loss_weight(t, 'v', 'x0').double() * plain,
                                   torch.ones_like(snr), atol=1e-5, rtol=1e-5)
    else:
        with pytest.raises(ValueError, match='v-prediction'):
            s.loss_weight(t, prediction, 'x0')


def test_ddpm_seeded():
    s = DiffusionSchedule(100)
    outs = []
    for _ in range(2):
        sampler = Sampler(s, 'ddpm')
        sampler.set_timesteps(20)
        g = torch.Generator().manual_seed(5)
        x = torch.randn(3, 4, generator=g)
        for i in range(20):
            x = sampler.step(torch.zeros_like(x), i, x, generator=g).prev_sample
        outs.append(x)
    assert torch.equal(outs[0], outs[1])


def test_training_timesteps_respect_train_t_max():
    from forest_model.errors import ConfigError
    from forest_model.world.config import preset
    from forest_model.world.diffusion import DiffusionSchedule

    schedule = DiffusionSchedule(1000, 'linear')
    gen = torch.Generator().manual_seed(0)
    t = schedule.sample_timesteps(20000, gen, 0.8)
    assert int(t.min()) == 0 and int(t.max()) == 799
    assert int(schedule.sample_timesteps(20000, gen).max()) == 999
    assert preset('cpu', sample_strength=0.8, train_t_max=0.8).train_t_max == 0.8
    with pytest.raises(ConfigError, match='below the sampling strength'):
        preset('cpu', sample_strength=0.6, sweep_strength=0.9, train_t_max=0.8)
    with pytest.raises(ConfigError, match='train_t_max'):
        preset('cpu', train_t_max=0.0)


def test_training_timestep_power_favours_the_noisy_end():
    """train_t_power p: density ~ t^(p - 1), so P(t < x T) = x^p."""
    from forest_model.errors import ConfigError
    from forest_model.world.config import preset
    from forest_model.world.diffusion import DiffusionSchedule

    schedule = DiffusionSchedule(1000, 'linear')
    gen = torch.Generator().manual_seed(0)
    t = schedule.sample_timesteps(100000, gen, 1.0, 2.0)
    assert t.dtype == torch.int64 and int(t.min()) >= 0 and int(t.max()) == 999
    assert abs(float((t < 500).float().mean()) - 0.25) < 0.01
    assert abs(float((t >= 900).float().mean()) - 0.19) < 0.01
    capped = schedule.sample_timesteps(100000, gen, 0.8, 2.0)
    assert int(capped.max()) == 799 and abs(float((capped < 400).float().mean()) - 0.25) < 0.01
    assert preset('cpu', train_t_power=2.0).train_t_power == 2.0
    with pytest.raises(ConfigError, match='train_t_power'):
        preset('cpu', train_t_power=0.0)
    for bad in ({'mask_loss': -1.0}, {'mask_loss_t_min': 1.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            preset('cpu', **bad)
