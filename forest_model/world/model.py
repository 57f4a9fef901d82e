# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""WorldModel: the library entry point shared by the ROS nodes and the evaluation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import os
from typing import Any

import numpy as np
import torch
from torch.profiler import record_function

from forest_model.errors import CheckpointError, ConfigError, InvalidInputError
from forest_model.types import StowIntent
from forest_model.world.batch import LatentStow, StowBatch, collate
from forest_model.world.checkpoint import FORMAT_WORLD, float_state, load_checkpoint
from forest_model.world.config import WorldConfig
from forest_model.world.decode import confidence, latent_medoid, medoid_sample, resolve_labels
from forest_model.world.diffusion import DiffusionSchedule, Scheduler
from forest_model.world.dit import ForestDiT
from forest_model.world.encode import StowMasks, encode_stows
from forest_model.world.placement import PlacementNet, placement_from_dict
from forest_model.world.precision import Precision, resolve_precision
from forest_model.world.sampling import PAPER_SAMPLING, SamplingConfig
from forest_model.world.vae import MaskVAE

__all__ = ['Prediction', 'WorldModel']


@dataclass
class Prediction:
    """Predicted post-stow state for one intent, slot-aligned with the request."""

    #: (S, R, R) bool, overlaps resolved (each pixel belongs to at most one slot). With
    #: several samples, the masks of the sample that agrees best with the others
    #: (decode.medoid_sample); a blend of samples is no physical outcome.
    slots: np.ndarray
    #: (S, R, R) float32 per-pixel occupancy probability, averaged over samples.
    prob: np.ndarray
    #: (R, R) uint16: 0 background, 1 new item, k + 1 slot k (the same sample as slots).
    labels: np.ndarray
    #: in [0, 1]: how far the new item's returned mask is to be trusted (decode.confidence):
    #: the soft IoU of the learned placement prior's probabilities to that mask (ranks the
    #: N-IoU on validation stows, docs/experiments/2026-12-18-product-figures.md); for a
    #: model without that prior, of the samples' mean occupancy to it.
    confidence: float


class WorldModel:
    """A trained FOREST world model (DiT + mask VAE) ready to predict."""

    def __init__(self, config: WorldConfig, dit: ForestDiT, vae: MaskVAE, *,
                 sampling: SamplingConfig = PAPER_SAMPLING, device: str | torch.device = 'cpu',
                 attention: str = 'grouped', placement: PlacementNet | None = None,
                 precision: Precision | str = 'fp32'):
        """:param sampling: the default of predict (a checkpoint's: its recipe's choice).
        :param placement: the learned placement prior; required when config.learned_prior.
        :param precision: the networks' arithmetic (world/precision.py): 'fp32', 'bf16',
            'auto' (bf16 where the hardware has it), or a resolved Precision.
        """
        if config.learned_prior and placement is None:
            raise ConfigError(f'{config.model_name}: learned_prior needs its placement network')
        self.config = config
        self.sampling = sampling
        self.device = torch.device(device)
        self.dit = dit.to(self.device).eval()
        self.vae = vae.to(self.device).eval()
        self.placement = (placement.to(self.device).eval()
                          if placement is not None and config.learned_prior else None)
        self.schedule = DiffusionSchedule(config.diffusion_steps)
        self.attention = attention
        self.precision = (precision if isinstance(precision, Precision)
                          else resolve_precision(precision, self.device))

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | torch.device = 'cpu',
             precision: Precision | str = 'fp32') -> WorldModel:
        """Load a world checkpoint (EMA weights) with its sampling config; CheckpointError
        when missing or broken."""
        data = load_checkpoint(path, FORMAT_WORLD, required=('ema', 'vae'))
        try:
            config = WorldConfig.from_dict(data['config'])
            sampling = SamplingConfig.from_dict(data['sampling'])
            dit = ForestDiT(config)
            dit.load_state_dict(float_state(data['ema']))
            vae = MaskVAE(config.vae)
            vae.load_state_dict(float_state(data['vae']))
            placement = None
            if config.learned_prior:
                if 'placement' not in data:
                    raise CheckpointError(f'checkpoint: {str(path)!r} uses the learned '
                                          f'placement prior but holds no placement network')
                placement = placement_from_dict(data['placement'])
        except (RuntimeError, ValueError, TypeError, KeyError, ConfigError) as exc:
            raise CheckpointError(f'checkpoint: {str(path)!r} does not match its config '
                                  f'({exc})') from exc
        return cls(config, dit, vae, sampling=sampling, device=device, placement=placement,
                   precision=precision)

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
    def encode(self, pre_slots: np.ndarray, pre_rgb: np.ndarray, item: np.ndarray,
               props: np.ndarray, intents: Sequence[StowIntent]) -> list[LatentStow]:
        """One LatentStow per intent (world/encode.py, the encoder training uses too); a
        model with neither slot prior nor residual prior gets no priors (the paper's)."""
        with self.precision.autocast(), record_function('forest.encode'):
            stows = encode_stows(self.vae, [StowMasks(pre_slots, pre_rgb, item, props,
                                                      intent.as_vector())
                                            for intent in intents],
                                 prior_masks=True, placement=self.placement)
        if not (self.config.slot_prior or self.config.residual_prior):
            for s in stows:
                s.prior0 = s.prior_masks = None
        return stows

    @torch.no_grad()
    def sample_latents(self, batch: StowBatch, generator: torch.Generator,
                       sampling: SamplingConfig | None = None, repeats: int = 1
                       ) -> torch.Tensor:
        """Reverse diffusion for a packed batch -> post-stow latents (sum S * repeats, c, h, w).

        With config.residual_prior the chain denoises the residual post - prior and the
        slot prior (batch.slot_prior()) is added back before decoding. Each stow joins the
        chain at the step of its mode's SDEdit strength (Scheduler.first_steps), from its
        slot prior noised to that step; until then its slots are left untouched.

        :param repeats: chains per stow (its samples), packed as batch.repeat_index orders
            them; what the chains share (condition tokens and their keys and values, the
            intent embedding and the modulations) is computed once per stow.
        """
        cfg, sampling = self.config, sampling or self.sampling
        batch = batch.to(self.device)
        scheduler = Scheduler(self.schedule, cfg.prediction, cfg.clip_sample)
        scheduler.set_timesteps(sampling.steps)
        counts = torch.tensor(batch.n_slots, device=self.device)
        index = batch.repeat_index(repeats).to(self.device)                 # (sum S * n,)
        sweep = batch.intent[:, 0] >= 0.5                                     # (B,)
        direct_s, sweep_s = (torch.tensor(s, dtype=torch.float64) for s in sampling.strengths)
        first = scheduler.first_steps(torch.where(sweep.cpu(), sweep_s, direct_s))   # (B,)
        first = first.to(self.device)
        first_slot = first.repeat_interleave(counts)[index]                   # (sum S * n,)
        shape = (len(index), cfg.latent_channels, cfg.latent_size, cfg.latent_size)
        noise = torch.randn(shape, generator=generator).to(self.device)
        prior = batch.slot_prior()[index]
        x0 = torch.zeros_like(noise) if cfg.residual_prior else prior
        ctx = self.dit.context(batch, self.attention, repeats)
        begin = int(first.min())
        ts = torch.tensor(scheduler.timesteps[begin:], device=self.device)   # (steps,)
        t_all = ts[:, None].expand(-1, batch.size)                           # (steps, B)
        mods = self.dit.modulations(t_all, ctx.psi_intent[None])             # [(steps, B, .)]
        x = noise
        for j, t in enumerate(scheduler.timesteps[begin:]):
            i = begin + j
            starting = first_slot == i
            if i > 0 and bool(starting.any()):                               # SDEdit start
                x = x.clone()
                x[starting] = scheduler.add_noise(x0[starting], noise[starting], t)
            out = self.dit(x, t_all[j], ctx, [m[j] for m in mods]).float()
            step = scheduler.step(out, t, x).prev_sample
            x = torch.where((first_slot <= i)[:, None, None, None], step, x)
        if cfg.residual_prior:
            x = x + prior
        return x

    @torch.no_grad()
    def decode_prob(self, latents: torch.Tensor) -> torch.Tensor:
        """(N, c, h, w) latents -> (N, R, R) occupancy probabilities (float32)."""
        return torch.sigmoid(self.vae.decode(latents).float())

    @torch.no_grad()
    def decode_batch(self, latents: torch.Tensor, batch: StowBatch,
                     stows: Sequence[LatentStow], prior_decode: bool, repeats: int = 1,
                     rows: torch.Tensor | None = None) -> torch.Tensor:
        """Sampled latents of a packed batch (sample_latents) -> (sum S * repeats, R, R)
        slot probabilities.

        With prior_decode (SamplingConfig; the stows need slot priors), prior-corrected
        decoding:
        p = clip(prior mask + sigmoid(D(z)) - sigmoid(D(z_prior)), 0, 1). A slot sampled at
        its prior returns its prior mask exactly; a moved slot keeps the decoder's change.
        The priors are decoded once per stow, not once per sample.

        :param rows: only these rows of latents are decoded (the result has one row per
            entry), e.g. the one sample of a stow that is kept.
        """
        prob = self.decode_prob(latents if rows is None else latents[rows])
        ordered = [stows[i] for i in batch.order]
        if not prior_decode or any(s.prior_masks is None for s in ordered):
            return prob
        index = batch.repeat_index(repeats).to(prob.device)
        if rows is not None:
            index = index[rows.to(prob.device)]
        prior = self.decode_prob(batch.slot_prior().to(self.device))[index]
        masks = torch.from_numpy(np.concatenate([s.prior_masks for s in ordered]))
        masks = masks.to(self.device)[index]
        return (masks.to(prob.dtype) + (prob - prior)).clamp_(0.0, 1.0)

    @staticmethod
    def keep_in_place(prob: torch.Tensor, prior_masks: np.ndarray | None, snap: float,
                      new_snap: float = 0.0) -> None:
        """SamplingConfig.snap_iou: a pre-existing slot (k >= 1) predicted with IoU >= snap to
        its pre-stow mask becomes that mask; SamplingConfig.new_snap_iou: the same for the
        new item (slot 0) and its slot prior (in place on the (..., S, R, R) probabilities,
        every sample at once)."""
        if prior_masks is None or (snap <= 0 and new_snap <= 0):
            return
        thresholds = torch.full((prob.shape[-3],), float(snap))
        thresholds[0] = float(new_snap)
        prior = torch.from_numpy(np.asarray(prior_masks, dtype=bool))       # (S, R, R)
        pred = prob > 0.5
        inter = (pred & prior).flatten(-2).sum(-1)                          # (..., S)
        union = (pred | prior).flatten(-2).sum(-1)
        keep = (thresholds > 0) & (union > 0) & (inter >= thresholds * union)
        prob[keep] = prior.to(prob.dtype).expand_as(prob)[keep]

    def _predict_batch(self, stows: list[LatentStow], sampling: SamplingConfig
                       ) -> list[Prediction]:
        """One Prediction per stow, its sampling.samples chains in one packed sampling call
        (the stows' shared context computed once)."""
        samples = sampling.samples
        generator = torch.Generator().manual_seed(int(sampling.seed))
        batch = collate(stows, max_slots=self.max_slots)
        with self.precision.autocast():
            with record_function('forest.sample'):
                latents = self.sample_latents(batch, generator, sampling, samples)
            with record_function('forest.decode'):
                rows, kept = self._rows_to_decode(latents, batch, samples)
                prob = self.decode_batch(latents, batch, stows, sampling.prior_decode,
                                         samples, rows=rows).cpu()
        per_stow = torch.split(prob, [n * s for n, s in zip(kept, batch.n_slots)])
        restored: list[torch.Tensor] = [None] * len(stows)                # type: ignore
        for j, i in enumerate(batch.order):
            restored[i] = per_stow[j].unflatten(0, (kept[j], batch.n_slots[j]))
        with record_function('forest.select'):
            return [self._select(stow, p, sampling) for stow, p in zip(stows, restored)]

    @staticmethod
    def _rows_to_decode(latents: torch.Tensor, batch: StowBatch, samples: int
                        ) -> tuple[torch.Tensor | None, list[int]]:
        """Which sampled latents to decode, and how many samples of each packed stow that
        keeps: every sample of a sweep insert (its medoid is chosen among the decoded masks);
        of a direct insert only the sample whose latents lie closest to the others'.

        On validation seed 6000 (418 direct inserts, the shipped 16 x 10) choosing the direct
        insert's sample among the latents gave every stow the N-IoU of the masks' medoid at
        a quarter of the decoding; on sweeps it lost 0.017
        (docs/experiments/2026-12-18-latent-medoid.md).
        """
        sweep = (batch.intent[:, 0] >= 0.5).tolist()
        if samples < 2 or all(sweep):
            return None, [samples] * len(sweep)
        rows, kept, start = [], [], 0
        for is_sweep, s in zip(sweep, batch.n_slots):
            block = torch.arange(start, start + samples * s)
            start += samples * s
            if is_sweep:
                rows.append(block)
                kept.append(samples)
                continue
            best = latent_medoid(latents[block].unflatten(0, (samples, s)))
            rows.append(block[best * s:(best + 1) * s])
            kept.append(1)
        return torch.cat(rows), kept

    def _select(self, stow: LatentStow, p: torch.Tensor, sampling: SamplingConfig
                ) -> Prediction:
        """A stow's samples' (n, S, R, R) probabilities -> its Prediction: keep-in-place,
        overlaps resolved, the medoid sample's masks, the mean occupancy, the confidence."""
        self.keep_in_place(p, stow.prior_masks, sampling.snap_iou, sampling.new_snap_iou)
        labels = resolve_labels(p)                                       # (n, R, R)
        slots = labels[:, None] == torch.arange(1, p.shape[1] + 1)[:, None, None]
        best = medoid_sample(slots)
        prob = p.mean(0)
        occupancy = (prob[0] if stow.prior_prob is None
                     else torch.from_numpy(stow.prior_prob))
        return Prediction(slots[best].numpy(), prob.numpy().astype(np.float32),
                          labels[best].numpy().astype(np.uint16),
                          float(confidence(occupancy, slots[best][0])))

    # -- the public API ----------------------------------------------------------------------
    def resolve(self, sampling: SamplingConfig | None = None, **changes: Any) -> SamplingConfig:
        """sampling (default: the model's) with the given fields changed (None: kept)."""
        try:
            out = (sampling or self.sampling).with_(**changes)
        except ConfigError as exc:
            raise InvalidInputError(str(exc)) from exc
        if not (self.config.slot_prior or self.config.residual_prior) and (
                min(out.strengths) < 1.0 or out.prior_decode):
            raise InvalidInputError(
                f'sampling: {self.name} has no slot prior to start SDEdit from or to decode '
                f'against; it needs strength 1 in both modes and prior-corrected decoding off '
                f'(got {out.describe()})')
        return out

    def predict(self, pre_slots: np.ndarray, pre_rgb: np.ndarray, item: np.ndarray,
                props: np.ndarray | Sequence[float], intents: Sequence[StowIntent], *,
                sampling: SamplingConfig | None = None,
                steps: int | None = None, samples: int | None = None,
                seed: int | None = None) -> list[Prediction]:
        """Predict the post-stow state for each intent, all intents x samples in one call.

        :param pre_slots: (S, R, R) bool; slot 0 is the new item and must be empty.
        :param pre_rgb: (R, R, 3) uint8 pre-stow image on the model grid.
        :param item: (R, R) bool canonical new-item mask.
        :param props: 6 item property bits (ItemProps.as_array()).
        :param intents: one or more StowIntent candidates.
        :param sampling: steps, samples, seed, strengths and decoding switches (default: the
            model's, ``self.sampling``); steps, samples and seed override its fields.
        :returns: one Prediction per intent, in order.
        """
        sampling = self.resolve(sampling, steps=steps, samples=samples, seed=seed)
        pre_slots, pre_rgb, item, props = self._validate(pre_slots, pre_rgb, item, props,
                                                         intents, sampling)
        return self._predict_batch(self.encode(pre_slots, pre_rgb, item, props, intents),
                                   sampling)

    def predict_groups(self, groups: Sequence[tuple], *, sampling: SamplingConfig | None = None,
                       steps: int | None = None, samples: int | None = None,
                       seed: int | None = None) -> list[list[Prediction]]:
        """Predict several pre-stow states, each with its own intents, in one sampling call
        (a pod's bins: the same item, a candidate list per bin).

        :param groups: (pre_slots, pre_rgb, item, props, intents) tuples, as predict takes.
        :returns: per group one Prediction per intent, in order.
        """
        sampling = self.resolve(sampling, steps=steps, samples=samples, seed=seed)
        stows, sizes = [], []
        for pre_slots, pre_rgb, item, props, intents in groups:
            pre_slots, pre_rgb, item, props = self._validate(pre_slots, pre_rgb, item, props,
                                                             intents, sampling)
            stows += self.encode(pre_slots, pre_rgb, item, props, intents)
            sizes.append(len(intents))
        if not stows:
            raise InvalidInputError('groups: none given')
        flat = self._predict_batch(stows, sampling)
        bounds = np.cumsum([0, *sizes])
        return [flat[a:b] for a, b in zip(bounds[:-1], bounds[1:])]

    def predict_many(self, requests: Sequence[tuple], *, sampling: SamplingConfig | None = None,
                     steps: int | None = None, samples: int | None = None,
                     seed: int | None = None, chunk: int = 32) -> list[Prediction]:
        """Predict many different stows, packed chunk stows per call (for evaluation).

        :param requests: (pre_slots, pre_rgb, item, props, intent) tuples.
        :param sampling: as for predict; chunk i is sampled with seed ``sampling.seed + i``.
        """
        sampling = self.resolve(sampling, steps=steps, samples=samples, seed=seed)
        n = sampling.samples
        stows = []
        for pre_slots, pre_rgb, item, props, intent in requests:
            pre_slots, pre_rgb, item, props = self._validate(pre_slots, pre_rgb, item, props,
                                                             [intent], sampling)
            stows += self.encode(pre_slots, pre_rgb, item, props, [intent])
        per_call = max(1, chunk // n)
        out: list[Prediction] = []
        for start in range(0, len(requests), per_call):
            out += self._predict_batch(stows[start:start + per_call],
                                       sampling.with_(seed=sampling.seed + start))
        return out

    def _validate(self, pre_slots, pre_rgb, item, props, intents, sampling: SamplingConfig):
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
        if not 1 <= int(sampling.steps) <= self.config.diffusion_steps:
            raise InvalidInputError(f'steps: expected 1..{self.config.diffusion_steps}, '
                                    f'got {sampling.steps}')
        return pre_slots, pre_rgb, item, props


def _describe(x) -> str:
    if isinstance(x, np.ndarray):
        return f'{x.shape} {x.dtype}'
    return type(x).__name__
