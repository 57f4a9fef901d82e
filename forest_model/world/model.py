# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""WorldModel: the library entry point shared by the ROS nodes and the evaluation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import os

import numpy as np
import torch

from forest_model.errors import CheckpointError, InvalidInputError
from forest_model.types import StowIntent
from forest_model.world.batch import LatentStow, StowBatch, collate
from forest_model.world.checkpoint import FORMAT_WORLD, load_checkpoint
from forest_model.world.config import WorldConfig
from forest_model.world.decode import confidence, resolve_labels
from forest_model.world.diffusion import DiffusionSchedule, Sampler
from forest_model.world.dit import ForestDiT
from forest_model.world.prior import new_item_prior
from forest_model.world.vae import MaskVAE

__all__ = ['Prediction', 'WorldModel']


@dataclass
class Prediction:
    """Predicted post-stow state for one intent, slot-aligned with the request."""

    #: (S, R, R) bool, overlaps resolved (each pixel belongs to at most one slot).
    slots: np.ndarray
    #: (S, R, R) float32 per-pixel occupancy probability, averaged over samples.
    prob: np.ndarray
    #: (R, R) uint16: 0 background, 1 new item, k + 1 slot k.
    labels: np.ndarray
    #: in [0, 1]: soft IoU of the new item's occupancy to its mask (see decode.confidence).
    confidence: float


def _float_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: (v.float() if v.is_floating_point() else v) for k, v in state.items()}


class WorldModel:
    """A trained FOREST world model (DiT + mask VAE) ready to predict."""

    def __init__(self, config: WorldConfig, dit: ForestDiT, vae: MaskVAE, *,
                 device: str | torch.device = 'cpu', sampler: str = 'ddim',
                 attention: str = 'grouped'):
        self.config = config
        self.device = torch.device(device)
        self.dit = dit.to(self.device).eval()
        self.vae = vae.to(self.device).eval()
        self.schedule = DiffusionSchedule(config.diffusion_steps, config.schedule)
        self.sampler_kind = sampler
        self.attention = attention
        #: SDEdit strength used by predict (config.sample_strength; settable for tuning).
        self.strength = float(config.sample_strength)

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | torch.device = 'cpu') -> WorldModel:
        """Load a world checkpoint (EMA weights); CheckpointError when missing or broken."""
        data = load_checkpoint(path, FORMAT_WORLD, required=('ema', 'vae'))
        try:
            config = WorldConfig.from_dict(data['config'])
            dit = ForestDiT(config)
            dit.load_state_dict(_float_state(data['ema']))
            vae = MaskVAE(config)
            vae.load_state_dict(_float_state(data['vae']))
        except (RuntimeError, ValueError, TypeError, KeyError) as exc:
            raise CheckpointError(f'checkpoint: {str(path)!r} does not match its config '
                                  f'({exc})') from exc
        return cls(config, dit, vae, device=device)

    @property
    def resolution(self) -> int:
        return self.config.resolution

    @property
    def max_slots(self) -> int:
        return self.config.max_slots

    @property
    def name(self) -> str:
        return self.config.model_name

    # -- building blocks -------------------------------------------------------------------
    @torch.no_grad()
    def encode(self, pre_slots: np.ndarray, pre_rgb: np.ndarray, item: np.ndarray,
               props: np.ndarray, intents: Sequence[StowIntent]) -> list[LatentStow]:
        """One LatentStow per intent (VAE latents of the pre slots, item, slot-0 prior)."""
        vecs = [intent.as_vector() for intent in intents]
        priors = [new_item_prior(pre_slots, item, v) for v in vecs]
        masks = np.concatenate([pre_slots[1:], item[None], np.stack(priors)]).astype(np.float32)
        z = self.vae.encode(torch.from_numpy(masks).to(self.device)).cpu().numpy()
        n = pre_slots.shape[0] - 1
        use_prior = self.config.slot_prior or self.config.residual_prior
        return [LatentStow(z[:n], z[n], pre_rgb, props, v,
                           prior0=z[n + 1 + i] if use_prior else None)
                for i, v in enumerate(vecs)]

    @torch.no_grad()
    def sample_latents(self, batch: StowBatch, steps: int, generator: torch.Generator,
                       strength: float | None = None) -> torch.Tensor:
        """Reverse diffusion for a packed batch -> post-stow latents (sum S, c, h, w).

        With config.residual_prior the chain denoises the residual post - prior and the
        slot prior (batch.slot_prior()) is added back before decoding.
        """
        cfg = self.config
        batch = batch.to(self.device)
        sampler = Sampler(self.schedule, self.sampler_kind, clip_sample=cfg.clip_sample,
                          prediction=cfg.prediction)
        sampler.set_timesteps(steps)
        n = sum(batch.n_slots)
        shape = (n, cfg.latent_channels, cfg.latent_size, cfg.latent_size)
        x = torch.randn(shape, generator=generator).to(self.device)
        strength = self.strength if strength is None else float(strength)
        # SDEdit start (strength < 1): the slot prior (zero residual) noised to timesteps[first].
        first = min(len(sampler.timesteps) - 1,
                    int(round(len(sampler.timesteps) * (1.0 - strength))))
        if first > 0:
            x0 = (torch.zeros_like(x) if cfg.residual_prior
                  else batch.slot_prior().to(self.device))
            t0 = torch.full((n,), sampler.timesteps[first], device=self.device)
            x = self.schedule.add_noise(x0, x, t0)
        ctx = self.dit.context(batch, self.attention)
        ts = torch.tensor(sampler.timesteps, device=self.device)             # (steps,)
        t_all = ts[:, None].expand(-1, batch.size)                           # (steps, B)
        mods_all = self.dit.modulations(t_all[first:], ctx.psi_intent[None])  # [(n, B, .)]
        for i in range(first, len(sampler.timesteps)):
            out = self.dit(x, t_all[i], ctx, [m[i - first] for m in mods_all])
            x = sampler.step(out, i, x, generator=generator).prev_sample
        if cfg.residual_prior:
            x = x + batch.slot_prior()
        return x

    @torch.no_grad()
    def decode_prob(self, latents: torch.Tensor) -> torch.Tensor:
        """(N, c, h, w) latents -> (N, R, R) occupancy probabilities."""
        return torch.sigmoid(self.vae.decode(latents))

    def _predict_batch(self, stows: list[LatentStow], groups: int, samples: int, steps: int,
                       seed: int) -> list[Prediction]:
        """stows = groups x samples (group-major); one packed sampling call."""
        generator = torch.Generator().manual_seed(int(seed))
        batch = collate(stows, max_slots=self.max_slots)
        prob = self.decode_prob(self.sample_latents(batch, steps, generator)).cpu()
        per_stow = list(torch.split(prob, list(batch.n_slots)))           # [(S, R, R)]
        restored: list[torch.Tensor] = [None] * len(stows)                # type: ignore
        for j, i in enumerate(batch.order):
            restored[i] = per_stow[j]
        out = []
        for g in range(groups):
            p = torch.stack(restored[g * samples:(g + 1) * samples]).mean(0)  # (S, R, R)
            labels = resolve_labels(p)                                       # (R, R)
            slots = labels[None] == torch.arange(1, p.shape[0] + 1)[:, None, None]
            out.append(Prediction(slots.numpy(), p.numpy().astype(np.float32),
                                  labels.numpy().astype(np.uint16),
                                  float(confidence(p[0], slots[0]))))
        return out

    # -- the public API ----------------------------------------------------------------------
    def predict(self, pre_slots: np.ndarray, pre_rgb: np.ndarray, item: np.ndarray,
                props, intents: Sequence[StowIntent], *, steps: int = 50, samples: int = 1,
                seed: int = 0) -> list[Prediction]:
        """Predict the post-stow state for each intent, all intents x samples in one call.

        :param pre_slots: (S, R, R) bool; slot 0 is the new item and must be empty.
        :param pre_rgb: (R, R, 3) uint8 pre-stow image on the model grid.
        :param item: (R, R) bool canonical new-item mask.
        :param props: 6 item property bits (ItemProps.as_array()).
        :param intents: one or more StowIntent candidates.
        :returns: one Prediction per intent, in order.
        """
        pre_slots, pre_rgb, item, props = self._validate(pre_slots, pre_rgb, item, props,
                                                         intents, steps, samples)
        stows = [s for s in self.encode(pre_slots, pre_rgb, item, props, intents)
                 for _ in range(samples)]
        return self._predict_batch(stows, len(intents), samples, steps, seed)

    def predict_many(self, requests: Sequence[tuple], *, steps: int = 50, samples: int = 1,
                     seed: int = 0, chunk: int = 32) -> list[Prediction]:
        """Predict many different stows, packed chunk stows per call (for evaluation).

        :param requests: (pre_slots, pre_rgb, item, props, intent) tuples.
        """
        stows = []
        for pre_slots, pre_rgb, item, props, intent in requests:
            pre_slots, pre_rgb, item, props = self._validate(pre_slots, pre_rgb, item, props,
                                                             [intent], steps, samples)
            stows += self.encode(pre_slots, pre_rgb, item, props, [intent]) * samples
        per_call = max(1, chunk // samples)
        out: list[Prediction] = []
        for start in range(0, len(requests), per_call):
            part = stows[start * samples:(start + per_call) * samples]
            out += self._predict_batch(part, len(part) // samples, samples, steps,
                                       seed + start)
        return out

    def _validate(self, pre_slots, pre_rgb, item, props, intents, steps, samples):
        r = self.resolution
        if not isinstance(pre_slots, np.ndarray) or pre_slots.dtype != bool \
                or pre_slots.ndim != 3 or pre_slots.shape[1:] != (r, r):
            raise InvalidInputError(f'pre_slots: expected (S, {r}, {r}) bool, got '
                                    f'{_describe(pre_slots)}')
        n = pre_slots.shape[0]
        if not 1 <= n <= self.max_slots:
            raise InvalidInputError(f'pre_slots: {n} slots (new item + {n - 1} items), the '
                                    f'model takes 1..{self.max_slots}')
        if pre_slots[0].any():
            raise InvalidInputError('pre_slots[0]: the new item slot must be empty before the '
                                    'stow')
        if not isinstance(pre_rgb, np.ndarray) or pre_rgb.dtype != np.uint8 \
                or pre_rgb.shape != (r, r, 3):
            raise InvalidInputError(f'pre_rgb: expected ({r}, {r}, 3) uint8, got '
                                    f'{_describe(pre_rgb)}')
        if not isinstance(item, np.ndarray) or item.dtype != bool or item.shape != (r, r):
            raise InvalidInputError(f'item: expected ({r}, {r}) bool, got {_describe(item)}')
        try:
            props = np.asarray(props, dtype=np.float32)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f'props: expected 6 numbers, got {props!r}') from exc
        if props.shape != (6,) or not np.isfinite(props).all():
            raise InvalidInputError(f'props: expected 6 finite values, got {props!r}')
        if len(intents) == 0:
            raise InvalidInputError('intents: at least one StowIntent is required')
        for i, intent in enumerate(intents):
            if not isinstance(intent, StowIntent):
                raise InvalidInputError(f'intents[{i}]: expected StowIntent, got '
                                        f'{type(intent).__name__}')
        if not 1 <= int(steps) <= self.config.diffusion_steps:
            raise InvalidInputError(f'steps: expected 1..{self.config.diffusion_steps}, '
                                    f'got {steps}')
        if int(samples) < 1:
            raise InvalidInputError(f'samples: expected >= 1, got {samples}')
        return pre_slots, pre_rgb, item, props


def _describe(x) -> str:
    if isinstance(x, np.ndarray):
        return f'{x.shape} {x.dtype}'
    return type(x).__name__
