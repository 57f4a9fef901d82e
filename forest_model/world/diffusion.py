# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Gaussian diffusion (paper appendix B): one schedule, epsilon- or v-prediction, DDIM.

The schedule (betas, alpha-bar) is the linear one of DDPM and DiT, precomputed once in
float64. ``Scheduler`` has the shape of diffusers' DDIM scheduler: ``set_timesteps``,
``add_noise``, ``step(model_output, timestep, sample)`` returning a small result object; it
walks a respaced subset of the training timesteps deterministically (DDIM, eta = 0).
Per-stow SDEdit strengths (``first_steps``) let stows of one packed batch join the chain at
different steps.

Symbols (code | paper / diffusers | meaning):

==================  =====================  ==============================================
``x0``              x_0                    the clean latent (see below)
``sample``          x_t                    the noisy latent at timestep t
``noise``, ``eps``  epsilon                the unit Gaussian noise of x_t
``alphas_cumprod``  alpha-bar_t            x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps
``betas``           beta_t                 1 - abar_t / abar_{t-1}
``v``               v                      sqrt(abar_t) eps - sqrt(1 - abar_t) x_0
==================  =====================  ==============================================

What x_0 is belongs to the caller: the post-stow latent (the paper) or, with
WorldConfig.residual_prior (our deviation), the residual post - slot prior, which the world
model adds back after sampling so an untrained residual starts at "nothing moves".

What the network outputs is WorldConfig.prediction: epsilon (the paper) or v (Salimans &
Ho 2022). The scheduler always steps on epsilon; ``DiffusionSchedule.epsilon`` converts.
Why v: an epsilon network's x_0 estimate is (x_t - sqrt(1 - abar) eps) / sqrt(abar), so at
the high-noise steps where the stow's outcome is decided its error is amplified up to
1/sqrt(abar) (~160x at t = 999).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import torch

__all__ = ['DiffusionSchedule', 'PREDICTIONS', 'Scheduler', 'SchedulerOutput']

#: what the denoiser predicts.
PREDICTIONS = ('epsilon', 'v')


class DiffusionSchedule:
    """Variance-preserving forward process x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps on
    the linear beta schedule (1e-4 .. 0.02 at T = 1000, rescaled for other T)."""

    def __init__(self, steps: int = 1000):
        self.num_train_timesteps = steps
        scale = 1000.0 / steps
        self.betas = np.linspace(scale * 1e-4, scale * 0.02, steps, dtype=np.float64)  # (T,)
        self.alphas_cumprod = np.cumprod(1.0 - self.betas)                            # (T,)

    def _gather(self, values: np.ndarray, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """values[t] as a (N, 1, 1, 1) tensor of like's dtype and device."""
        out = torch.from_numpy(values).to(like.device)[t.long()].to(like.dtype)
        return out.view(-1, *([1] * (like.dim() - 1)))

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """q(x_t | x_0); t holds one timestep per row of x0."""
        a, s = self._scales(t, x0)
        return a * x0 + s * noise

    def _scales(self, t: torch.Tensor, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """sqrt(abar_t), sqrt(1 - abar_t) per row, shaped to broadcast against like."""
        return (self._gather(np.sqrt(self.alphas_cumprod), t, like),
                self._gather(np.sqrt(1.0 - self.alphas_cumprod), t, like))

    def target(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor,
               prediction: str) -> torch.Tensor:
        """What a denoiser of the given prediction type should output at x_t."""
        if prediction == 'epsilon':
            return noise
        a, s = self._scales(t, x0)
        return a * noise - s * x0

    @staticmethod
    def epsilon(output: torch.Tensor, sample: torch.Tensor, abar: float,
                prediction: str) -> torch.Tensor:
        """A denoiser's output at x_t = sample (abar = abar_t) as an epsilon estimate."""
        if prediction == 'epsilon':
            return output
        return math.sqrt(abar) * output + math.sqrt(1.0 - abar) * sample

    def sample_timesteps(self, n: int, generator: torch.Generator | None = None
                         ) -> torch.Tensor:
        """Training timesteps (n,), uniform on [0, T)."""
        return torch.randint(0, self.num_train_timesteps, (n,), generator=generator)


@dataclass
class SchedulerOutput:
    """Result of one reverse step."""

    #: x_{t_prev}
    prev_sample: torch.Tensor
    #: the model's current estimate of x_0
    pred_original_sample: torch.Tensor


class Scheduler:
    """DDIM (eta = 0) on a respacing of one DiffusionSchedule."""

    def __init__(self, schedule: DiffusionSchedule, prediction: str = 'epsilon',
                 clip_sample: float | None = None):
        if prediction not in PREDICTIONS:
            raise ValueError(f'prediction: expected one of {PREDICTIONS}, got {prediction!r}')
        self.schedule = schedule
        self.prediction = prediction
        self.clip_sample = clip_sample
        #: the respaced timesteps, T-1 first.
        self.timesteps: list[int] = []
        self._prev: dict[int, int] = {}

    def set_timesteps(self, num_inference_steps: int) -> None:
        """Evenly spaced timesteps from T-1 down to 0 (num_inference_steps of them)."""
        big_t = self.schedule.num_train_timesteps
        if not 1 <= num_inference_steps <= big_t:
            raise ValueError(f'steps: expected 1..{big_t}, got {num_inference_steps}')
        ts = np.linspace(0, big_t - 1, num_inference_steps).round().astype(np.int64)
        self.timesteps = [int(t) for t in ts[::-1]]
        self._prev = {t: p for t, p in zip(self.timesteps, self.timesteps[1:] + [-1])}

    def first_steps(self, strengths: Sequence[float] | torch.Tensor) -> torch.Tensor:
        """Index into ``timesteps`` at which a chain of each SDEdit strength starts: 0 for
        strength 1 (pure noise), later for weaker ones, which run only their last share."""
        n = len(self.timesteps)
        s = torch.as_tensor(strengths, dtype=torch.float64)
        return (n * (1.0 - s)).round().long().clamp(0, n - 1)

    def add_noise(self, original_samples: torch.Tensor, noise: torch.Tensor,
                  timesteps: torch.Tensor | int) -> torch.Tensor:
        """q(x_t | x_0) at one timestep per row (or one for all)."""
        t = torch.as_tensor(timesteps).long()
        if t.dim() == 0:
            t = t.expand(original_samples.shape[0])
        return self.schedule.add_noise(original_samples, noise, t)

    def step(self, model_output: torch.Tensor, timestep: int, sample: torch.Tensor
             ) -> SchedulerOutput:
        """One reverse step from timestep (one of ``timesteps``) given the denoiser's output
        (epsilon or v) at sample = x_t."""
        abar = self.schedule.alphas_cumprod
        prev = self._prev[int(timestep)]
        a_t = float(abar[int(timestep)])
        a_prev = float(abar[prev]) if prev >= 0 else 1.0
        eps = self.schedule.epsilon(model_output, sample, a_t, self.prediction)
        x0 = (sample - math.sqrt(1 - a_t) * eps) / math.sqrt(a_t)
        if self.clip_sample is not None:
            x0 = x0.clamp(-self.clip_sample, self.clip_sample)
            eps = (sample - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        out = math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
        return SchedulerOutput(out, x0)
