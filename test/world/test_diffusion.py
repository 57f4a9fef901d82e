# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One float64 schedule; DDIM and DDPM schedulers on its respacing; SDEdit starts; seeding."""

import math

import numpy as np
import pytest
import torch

from forest_model.world.diffusion import DiffusionSchedule, Scheduler


def test_schedule_float64_monotone():
    s = DiffusionSchedule(1000)
    assert s.alphas_cumprod.dtype == np.float64 and s.betas.dtype == np.float64
    assert np.all(np.diff(s.alphas_cumprod) < 0)
    assert s.alphas_cumprod[0] > 0.99 and s.alphas_cumprod[-1] < 1e-2
    assert s.betas[0] == pytest.approx(1e-4) and s.betas[-1] == pytest.approx(0.02)


def test_add_noise_closed_form():
    s = DiffusionSchedule(1000)
    x0, eps = torch.randn(3, 4, 2, 2), torch.randn(3, 4, 2, 2)
    t = torch.tensor([0, 500, 999])
    xt = s.add_noise(x0, eps, t)
    a = s.alphas_cumprod[500]
    torch.testing.assert_close(xt[1], math.sqrt(a) * x0[1] + math.sqrt(1 - a) * eps[1])
    scheduler = Scheduler(s)
    torch.testing.assert_close(scheduler.add_noise(x0, eps, 500)[1], xt[1])   # one t for all


def test_set_timesteps_respacing():
    scheduler = Scheduler(DiffusionSchedule(1000))
    scheduler.set_timesteps(50)
    assert len(scheduler.timesteps) == 50
    assert scheduler.timesteps[0] == 999 and scheduler.timesteps[-1] == 0
    assert all(a > b for a, b in zip(scheduler.timesteps, scheduler.timesteps[1:]))
    with pytest.raises(ValueError, match='steps'):
        scheduler.set_timesteps(0)


def test_first_steps_of_sdedit_strengths():
    """Strength 1 starts at the first step; s < 1 runs the last s of the steps."""
    scheduler = Scheduler(DiffusionSchedule(1000))
    scheduler.set_timesteps(10)
    assert scheduler.first_steps([1.0, 0.8, 0.5, 1e-6]).tolist() == [0, 2, 5, 9]


@pytest.mark.parametrize('prediction', ['epsilon', 'v'])
@pytest.mark.parametrize('steps', [10, 1000])
def test_oracle_denoiser_recovers_x0(steps, prediction):
    """With the true epsilon (or v) as the model output, DDIM lands on x0."""
    s = DiffusionSchedule(1000)
    x0 = torch.randn(2, 4, 4, 4, dtype=torch.float64)
    scheduler = Scheduler(s, prediction=prediction)
    scheduler.set_timesteps(steps)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(x0.shape, generator=g, dtype=torch.float64)
    for t in scheduler.timesteps:
        a = s.alphas_cumprod[t]
        eps = (x - math.sqrt(a) * x0) / math.sqrt(1 - a)          # the ideal denoiser
        out = eps if prediction == 'epsilon' else math.sqrt(a) * eps - math.sqrt(1 - a) * x0
        step = scheduler.step(out, t, x)
        torch.testing.assert_close(step.pred_original_sample, x0, atol=1e-6, rtol=1e-6)
        x = step.prev_sample
    torch.testing.assert_close(x, x0, atol=1e-6, rtol=1e-6)


def test_v_target_round_trips_to_epsilon():
    s = DiffusionSchedule(1000)
    x0 = torch.randn(3, 4, 2, 2, dtype=torch.float64)
    eps = torch.randn(3, 4, 2, 2, dtype=torch.float64)
    t = torch.tensor([0, 400, 999])
    xt = s.add_noise(x0, eps, t)
    v = s.target(x0, eps, t, 'v')
    assert s.target(x0, eps, t, 'epsilon') is eps                  # the noise itself
    for row, tt in enumerate(t.tolist()):
        back = s.epsilon(v[row], xt[row], float(s.alphas_cumprod[tt]), 'v')
        torch.testing.assert_close(back, eps[row], atol=1e-9, rtol=1e-9)


def test_training_timesteps_are_uniform():
    schedule = DiffusionSchedule(1000)
    t = schedule.sample_timesteps(20000, torch.Generator().manual_seed(0))
    assert t.dtype == torch.int64 and int(t.min()) == 0 and int(t.max()) == 999
    assert abs(float((t < 500).float().mean()) - 0.5) < 0.02
