# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Gaussian diffusion (paper appendix B): one schedule, epsilon- or v-prediction, DDPM and DDIM.

The schedule (betas, alpha-bar) is precomputed once in float64. Sampling follows the
diffusers scheduler API (``set_timesteps``, ``step``, ``add_noise``): both samplers walk a
respaced subset of the training timesteps; DDIM is the deterministic update (eta = 0) and
DDPM the ancestral one (eta = 1, which on the full 1000 steps is exactly the DDPM posterior).

What x_0 is belongs to the caller: the post-stow latent (the paper) or, with
WorldConfig.residual_prior (our deviation), the residual post - slot prior, which the world
model adds back after sampling so an untrained residual starts at "nothing moves".

What the network outputs is WorldConfig.prediction: epsilon (the paper) or
v = sqrt(abar) eps - sqrt(1 - abar) x_0 (Salimans & Ho 2022). The samplers always step on
epsilon; ``DiffusionSchedule.epsilon`` converts. Why v: an epsilon network's x_0 estimate
is (x_t - sqrt(1 - abar) eps) / sqrt(abar), so at the high-noise steps where the stow's
outcome is decided its error is amplified up to 1/sqrt(abar) (~160x at t = 999) and the
epsilon-MSE barely penalizes it (world/config.py has the measurement).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import torch

__all__ = ['DiffusionSchedule', 'PREDICTIONS', 'Sampler', 'SamplerOutput', 'SAMPLERS']

SAMPLERS = {'ddim': 0.0, 'ddpm': 1.0}
#: what the denoiser predicts.
PREDICTIONS = ('epsilon', 'v')


def _betas(kind: str, steps: int) -> np.ndarray:
    if kind == 'linear':   # DDPM / DiT: 1e-4 .. 0.02 at T = 1000, rescaled for other T
        scale = 1000.0 / steps
        return np.linspace(scale * 1e-4, scale * 0.02, steps, dtype=np.float64)
    # cosine (Nichol & Dhariwal 2021)
    s = 0.008
    f = np.cos((np.arange(steps + 1, dtype=np.float64) / steps + s) / (1 + s) * math.pi / 2) ** 2
    return np.clip(1 - f[1:] / f[:-1], 0.0, 0.999)


class DiffusionSchedule:
    """Variance-preserving forward process x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps."""

    def __init__(self, steps: int = 1000, kind: str = 'cosine'):
        self.num_train_timesteps = steps
        self.kind = kind
        self.betas = _betas(kind, steps)                       # (T,) float64, beta_t
        self.alphas_cumprod = np.cumprod(1.0 - self.betas)     # (T,) float64, abar_t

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

    def snr(self, t: torch.Tensor) -> torch.Tensor:
        """Signal-to-noise ratio abar_t / (1 - abar_t) per timestep, float32 (n,)."""
        abar = torch.from_numpy(self.alphas_cumprod).to(t.device)[t.long()]
        return (abar / (1.0 - abar)).float()

    def target(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor,
               prediction: str) -> torch.Tensor:
        """What a denoiser of the given prediction type should output at x_t."""
        if prediction == 'epsilon':
            return noise
        a, s = self._scales(t, x0)
        return a * noise - s * x0

    def predict_x0(self, output: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor,
                   prediction: str) -> torch.Tensor:
        """A denoiser's x_0 estimate from its output at x_t (one timestep per row)."""
        a, s = self._scales(t, x_t)
        if prediction == 'v':
            return a * x_t - s * output
        return (x_t - s * output) / a

    def loss_weight(self, t: torch.Tensor, prediction: str, weighting: str = 'uniform',
                    min_snr_gamma: float = 0.0) -> torch.Tensor | None:
        """Per-timestep weights of the prediction's MSE, or None (uniform).

        The plain MSE weighs x_0 errors by SNR (epsilon) or SNR + 1 (v). 'min_snr' (Hang et
        al. 2023) caps that x_0 weight at gamma: epsilon-MSE gets min(SNR, g) / SNR, v-MSE
        min(SNR, g) / (SNR + 1). 'x0' makes it 1 at every timestep: v-MSE / (SNR + 1).
        """
        if weighting == 'uniform':
            return None
        snr = self.snr(t)
        if weighting == 'x0':
            if prediction != 'v':
                raise ValueError('x0 weighting: needs v-prediction')
            return 1.0 / (snr + 1.0)
        if weighting != 'min_snr':
            raise ValueError(f'weighting: expected uniform, min_snr or x0, got {weighting!r}')
        capped = snr.clamp(max=float(min_snr_gamma))
        return capped / snr if prediction == 'epsilon' else capped / (snr + 1.0)

    @staticmethod
    def epsilon(output: torch.Tensor, sample: torch.Tensor, abar: float,
                prediction: str) -> torch.Tensor:
        """A denoiser's output at x_t = sample (abar = abar_t) as an epsilon estimate."""
        if prediction == 'epsilon':
            return output
        return math.sqrt(abar) * output + math.sqrt(1.0 - abar) * sample

    def sample_timesteps(self, n: int, generator: torch.Generator | None = None,
                         max_fraction: float = 1.0, power: float = 1.0) -> torch.Tensor:
        """Training timesteps (n,) in [0, max_fraction * T): uniform (power 1), or with a
        density rising as t^(power - 1) towards the noisy end (power > 1)."""
        high = max(1, min(self.num_train_timesteps,
                          int(math.ceil(max_fraction * self.num_train_timesteps))))
        if power == 1.0:
            return torch.randint(0, high, (n,), generator=generator)
        u = torch.rand(n, generator=generator, dtype=torch.float64)
        return (high * u.pow(1.0 / power)).long().clamp_(0, high - 1)


@dataclass
class SamplerOutput:
    """Result of one reverse step."""

    #: x_{t_prev}
    prev_sample: torch.Tensor
    #: the model's current estimate of x_0
    pred_original_sample: torch.Tensor


class Sampler:
    """DDIM (eta = 0) or DDPM (eta = 1) on a respacing of one DiffusionSchedule."""

    def __init__(self, schedule: DiffusionSchedule, kind: str = 'ddim',
                 clip_sample: float | None = None, prediction: str = 'epsilon'):
        if kind not in SAMPLERS:
            raise ValueError(f'sampler: expected one of {sorted(SAMPLERS)}, got {kind!r}')
        if prediction not in PREDICTIONS:
            raise ValueError(f'prediction: expected one of {PREDICTIONS}, got {prediction!r}')
        self.schedule = schedule
        self.prediction = prediction
        self.eta = SAMPLERS[kind]
        self.clip_sample = clip_sample
        self.timesteps: list[int] = []

    def set_timesteps(self, num_inference_steps: int) -> None:
        """Evenly spaced timesteps from T-1 down to 0 (num_inference_steps of them)."""
        big_t = self.schedule.num_train_timesteps
        if not 1 <= num_inference_steps <= big_t:
            raise ValueError(f'steps: expected 1..{big_t}, got {num_inference_steps}')
        ts = np.linspace(0, big_t - 1, num_inference_steps).round().astype(np.int64)
        self.timesteps = [int(t) for t in ts[::-1]]

    def _coefficients(self, i: int) -> tuple[float, float, float]:
        """sqrt(abar_t), sqrt(abar_prev), sigma for the i-th step (float64 math)."""
        abar = self.schedule.alphas_cumprod
        t = self.timesteps[i]
        a_t = abar[t]
        a_prev = abar[self.timesteps[i + 1]] if i + 1 < len(self.timesteps) else 1.0
        sigma = self.eta * math.sqrt((1 - a_prev) / (1 - a_t) * (1 - a_t / a_prev))
        return a_t, a_prev, sigma

    def step(self, model_output: torch.Tensor, i: int, sample: torch.Tensor,
             generator: torch.Generator | None = None) -> SamplerOutput:
        """One reverse step from timesteps[i] given the denoiser's output (epsilon or v)."""
        a_t, a_prev, sigma = self._coefficients(i)
        eps = self.schedule.epsilon(model_output, sample, a_t, self.prediction)
        x0 = (sample - math.sqrt(1 - a_t) * eps) / math.sqrt(a_t)
        if self.clip_sample is not None:
            x0 = x0.clamp(-self.clip_sample, self.clip_sample)
            eps = (sample - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        prev = math.sqrt(a_prev) * x0 + math.sqrt(max(1 - a_prev - sigma ** 2, 0.0)) * eps
        if sigma > 0:
            where = generator.device if generator is not None else sample.device
            noise = torch.randn(sample.shape, generator=generator, dtype=sample.dtype,
                                device=where).to(sample.device)
            prev = prev + sigma * noise
        return SamplerOutput(prev, x0)
