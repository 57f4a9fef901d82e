# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Train the FOREST world model: denoising MSE (epsilon or v) on packed slot latents, EMA, DDP."""

from __future__ import annotations

from collections.abc import Callable
import copy
from dataclasses import dataclass, field
import math
import os
import time
from typing import Any

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from forest_model.errors import ConfigError
from forest_model.geometry import copy_paste_gravity, n_iou, o_iou
from forest_model.stage1.sample import Sample, with_item
from forest_model.train.distributed import DistInfo, min_over_ranks
from forest_model.train.recipes import Recipe, WorldRecipe
from forest_model.types import StowIntent
from forest_model.world.batch import LatentStow, StowBatch, collate
from forest_model.world.checkpoint import (
    FORMAT_WORLD,
    VERSION,
    float_state,
    half_state,
    save_checkpoint,
)
from forest_model.world.config import WorldConfig
from forest_model.world.diffusion import DiffusionSchedule
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.placement import PlacementNet, placement_to_dict
from forest_model.world.precision import Precision, resolve_precision
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import MaskVAE

__all__ = ['DenoiseLoss', 'HeldOut', 'WorldResult', 'WorldTraining', 'evaluate_world',
           'export_checkpoint', 'setup_training', 'steps_in_budget', 'train_step',
           'train_world']


class DenoiseLoss(nn.Module):
    """L = E ||f_theta(x_t, t | context) - target||^2 over every post-stow slot latent.

    target is eps (the paper) or v (config.prediction). x_0 is the post latent (the paper)
    or, with config.residual_prior, the residual post - slot prior: noise is added to what
    the model must change relative to "nothing moves / copy-paste+gravity".
    """

    def __init__(self, dit: ForestDiT, schedule: DiffusionSchedule, attention: str = 'grouped'):
        super().__init__()
        self.dit = dit
        self.schedule = schedule
        self.attention = attention

    def forward(self, batch: StowBatch, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        counts = torch.tensor(batch.n_slots, device=t.device)
        t_slot = t.repeat_interleave(counts)                              # (sum S,)
        x0 = batch.post                                                   # (sum S, c, h, w)
        if self.dit.config.residual_prior:
            x0 = x0 - batch.slot_prior()
        x_t = self.schedule.add_noise(x0, noise, t_slot)                  # (sum S, c, h, w)
        ctx = self.dit.context(batch, self.attention)
        target = self.schedule.target(x0, noise, t_slot, self.dit.config.prediction)
        return F.mse_loss(self.dit(x_t, t, ctx).float(), target)


@dataclass
class WorldResult:
    ema: ForestDiT
    step: int
    #: (step, loss)
    loss_history: list[tuple[int, float]] = field(default_factory=list)
    #: (step, held-out N-IoU, O-IoU)
    eval_history: list[tuple[int, float, float]] = field(default_factory=list)
    samples_per_s: float = 0.0
    seconds: float = 0.0
    baseline_n_iou: float = float('nan')
    #: held-out (N-IoU, O-IoU) of the starting weights (with init and held), at the
    #: evaluations' sampling; None when not measured.
    start_eval: tuple[float, float] | None = None
    #: the step whose EMA weights ``ema`` holds (keep_best: the best held-out one; 0 = the
    #: start's).
    kept_step: int = 0


def _requests(samples: list[Sample]):
    return [(s.pre_slots, s.pre_rgb, s.item, s.props, StowIntent.from_vector(s.intent))
            for s in samples]


def evaluate_world(model: WorldModel, held: list[Sample],
                   sampling: SamplingConfig | None = None, item: str = 'post'
                   ) -> tuple[float, float]:
    """Mean N-IoU and O-IoU of model predictions on held-out samples (sampling: default the
    model's; item: the new item's source, stage1.sample.ITEM_SOURCES)."""
    preds = model.predict_many(_requests(with_item(held, item) if item != 'post' else held),
                               sampling=sampling, chunk=32)
    n = [n_iou(p.slots, s.post_slots) for p, s in zip(preds, held)]
    o = [o_iou(p.slots, s.post_slots) for p, s in zip(preds, held)]
    return float(np.mean(n)), float(np.nanmean(o)) if np.isfinite(o).any() else float('nan')


def baseline_n_iou(held: list[Sample]) -> float:
    return float(np.mean([n_iou(copy_paste_gravity(s.pre_slots, s.item, s.intent),
                                s.post_slots) for s in held]))


def _lr_lambda(warmup: int, iters: int, final: float):
    def f(step: int) -> float:
        cos = 0.5 * (1 + math.cos(math.pi * min(step, iters) / max(iters, 1)))
        return min(1.0, (step + 1) / max(warmup, 1)) * (final + (1 - final) * cos)
    return f


def checkpoint_dict(recipe: Recipe, model: ForestDiT, ema: ForestDiT, vae: MaskVAE,
                    step: int, optimizer: torch.optim.Optimizer | None = None,
                    result: WorldResult | None = None, placement: PlacementNet | None = None
                    ) -> dict[str, Any]:
    data = {'format': FORMAT_WORLD, 'version': VERSION, 'config': recipe.model.to_dict(),
            'recipe': recipe.to_dict(), 'sampling': recipe.sampling.to_dict(),
            'model': model.state_dict(), 'ema': ema.state_dict(), 'vae': vae.state_dict(),
            'step': int(step)}
    if placement is not None and recipe.model.learned_prior:
        data['placement'] = placement_to_dict(placement)
    if optimizer is not None:
        data['optimizer'] = optimizer.state_dict()
    if result is not None:
        data['history'] = {'loss': [list(x) for x in result.loss_history],
                           'eval': [list(x) for x in result.eval_history],
                           'samples_per_s': result.samples_per_s,
                           'seconds': result.seconds,
                           'baseline_n_iou': result.baseline_n_iou,
                           'kept_step': result.kept_step}
    return data


def export_checkpoint(full: dict[str, Any], path: str | os.PathLike) -> None:
    """The shipped file: EMA weights in float16, the VAE in float32, config and history."""
    slim = {k: v for k, v in full.items() if k not in ('model', 'optimizer', 'ema')}
    slim['ema'] = half_state(full['ema'])
    save_checkpoint(slim, path)


def steps_in_budget(step: int, start: int, iters: int, seconds: float, elapsed: float) -> int:
    """The steps a run with a wall-clock budget of seconds ends after (WorldRecipe.seconds):
    the rate of its steps start..step (elapsed seconds) sets how many fit, at most iters and
    at least one more than step + 1."""
    fit = step + 1 + int((seconds - elapsed) * (step + 1 - start) / elapsed)
    return min(iters, max(step + 2, fit))


@dataclass
class WorldTraining:
    """One world-model run in progress (setup_training): the networks, the optimiser and its
    schedule, the batch stream, the steps to run and what has been measured."""

    model: ForestDiT
    ema: ForestDiT
    opt: torch.optim.Optimizer
    loss_fn: nn.Module
    schedule: DiffusionSchedule
    #: the stream of batches, timesteps and noise.
    gen: torch.Generator
    result: WorldResult
    #: the first step (a resumed run's saved step) and the step count the run ends at (the
    #: time budget may lower it).
    start: int
    iters: int
    #: stows per step on this process.
    batch_size: int
    #: learning-rate factor of a step; the time budget refits it to iters.
    lr_at: Callable[[int], float]
    sched: torch.optim.lr_scheduler.LambdaLR | None = None


def setup_training(recipe: Recipe, *, seed: int, device: str = 'cpu',
                   resume: dict[str, Any] | None = None,
                   init: dict[str, torch.Tensor] | None = None,
                   dist: DistInfo | None = None) -> WorldTraining:
    """The networks (from seed, init's weights, or resume's run), the optimiser, the warm-up
    and cosine schedule, the loss (DDP-wrapped over dist's processes) and the batch stream of
    a run of recipe.model with recipe.world's settings (train_world's parameters)."""
    dist = dist or DistInfo()
    config, opt_cfg = recipe.model, recipe.world
    if opt_cfg.batch_size % dist.world_size:
        raise ConfigError(f'batch_size: {opt_cfg.batch_size} does not divide over '
                          f'{dist.world_size} processes')
    torch.manual_seed(seed)
    model = ForestDiT(config)
    if init is not None:
        model.load_state_dict(float_state(init))
    model = model.to(device)
    ema = copy.deepcopy(model).eval().requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=opt_cfg.lr, weight_decay=0.0)
    start = 0
    result = WorldResult(ema, 0)
    if resume is not None:
        model.load_state_dict(resume['model'])
        ema.load_state_dict(resume['ema'])
        opt.load_state_dict(resume['optimizer'])
        start = int(resume['step'])
        hist = resume.get('history', {})
        result.loss_history = [tuple(x) for x in hist.get('loss', [])]
        result.eval_history = [tuple(x) for x in hist.get('eval', [])]
    schedule = DiffusionSchedule(config.diffusion_steps)
    loss_fn: nn.Module = DenoiseLoss(model, schedule)
    run = WorldTraining(
        model, ema, opt, DistributedDataParallel(loss_fn) if dist.enabled else loss_fn,
        schedule, torch.Generator().manual_seed(seed * 1000 + dist.rank + 7919 * start),
        result, start, opt_cfg.iters, opt_cfg.batch_size // dist.world_size,
        _lr_lambda(opt_cfg.warmup, opt_cfg.iters, opt_cfg.final_lr))
    run.sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: run.lr_at(s + start))
    return run


def train_step(run: WorldTraining, train: list[LatentStow], step: int, recipe: Recipe,
               device: str = 'cpu', precision: Precision | None = None) -> torch.Tensor:
    """One optimizer step on a batch drawn from train, then the EMA update; the loss."""
    config, opt_cfg = recipe.model, recipe.world
    run.model.train()
    idx = torch.randint(0, len(train), (run.batch_size,), generator=run.gen).tolist()
    batch = collate([train[i] for i in idx], max_slots=config.max_slots,
                    generator=run.gen).to(device)
    t = run.schedule.sample_timesteps(batch.size, run.gen).to(device)
    noise = torch.randn(batch.post.shape, generator=run.gen).to(device)
    with (precision or resolve_precision('fp32')).autocast():
        loss = run.loss_fn(batch, t, noise)
    run.opt.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(run.model.parameters(), opt_cfg.grad_clip)
    run.opt.step()
    run.sched.step()
    decay = min(opt_cfg.ema_decay, (1 + step) / (10 + step))
    with torch.no_grad():
        for pe, pm in zip(run.ema.parameters(), run.model.parameters()):
            pe.lerp_(pm, 1 - decay)
    return loss


def _fit_budget(run: WorldTraining, step: int, opt_cfg: WorldRecipe, elapsed: float,
                dist: DistInfo, device: str, bar: tqdm) -> None:
    """The time budget at the end of the warm-up: iters (agreed over the ranks) and the
    cosine refit to the steps that fit."""
    run.iters = min_over_ranks(dist, steps_in_budget(step, run.start, run.iters,
                                                     opt_cfg.seconds, elapsed), device)
    run.lr_at = _lr_lambda(opt_cfg.warmup, run.iters, opt_cfg.final_lr)
    bar.total = run.iters
    tqdm.write(f'seconds {opt_cfg.seconds:g}: {(step + 1 - run.start) / elapsed:.2f} '
               f'steps/s over the warm-up -> {run.iters} steps')


@dataclass
class HeldOut:
    """The held-out evaluation of a run: its stows, the sampling and the new item it predicts
    with, and keep_best's best EMA weights so far."""

    held: list[Sample]
    config: WorldConfig
    vae: MaskVAE
    sampling: SamplingConfig
    #: the new item's source (stage1.sample.ITEM_SOURCES).
    item: str
    precision: Precision
    #: the placement prior the run trains with.
    placement: PlacementNet | None
    keep_best: bool
    #: keep_best: (held-out N-IoU, step, EMA weights, the placement prior they go with).
    best: tuple[float, int, dict[str, torch.Tensor], PlacementNet | None] | None = None

    @classmethod
    def of(cls, recipe: Recipe, held: list[Sample], vae: MaskVAE,
           placement: PlacementNet | None, precision: Precision) -> HeldOut:
        """keep_best (with held stows): at the served sampling, on the induct item where every
        held stow has one; else one sample of eval_steps on the post-stow item."""
        keep_best = recipe.world.keep_best and bool(held)
        sampling = (recipe.sampling if keep_best
                    else recipe.sampling.with_(steps=recipe.world.eval_steps, samples=1))
        item = 'induct' if keep_best and all(s.induct_item is not None for s in held) \
            else 'post'
        return cls(held, recipe.model, vae, sampling, item, precision, placement, keep_best)

    def evaluate(self, weights: ForestDiT, prior: PlacementNet | None = None
                 ) -> tuple[float, float]:
        """Held-out (N-IoU, O-IoU) of weights with prior (default the run's)."""
        wm = WorldModel(self.config, copy.deepcopy(weights).cpu(), copy.deepcopy(self.vae).cpu(),
                        sampling=self.sampling,
                        placement=self.placement if prior is None else prior,
                        precision=self.precision)
        return evaluate_world(wm, self.held, item=self.item)

    def offer(self, niou: float, step: int, ema: ForestDiT, prior: PlacementNet | None
              ) -> None:
        """keep_best: the EMA weights of step are the best so far when niou beats the best."""
        if self.keep_best and (self.best is None or niou > self.best[0]):
            self.best = (niou, step, copy.deepcopy(ema.state_dict()), prior)

    def say_kept(self) -> None:
        """keep_best: which step's weights the run kept."""
        if self.best is not None:
            tqdm.write(f'keep_best: the EMA weights of step {self.best[1]} '
                       + ('(the start: no step beat it on the held-out stows)'
                          if self.best[1] == 0 else f'(held-out N-IoU {self.best[0]:.3f})'))

    def evaluate_start(self, run: WorldTraining, prior: PlacementNet | None) -> None:
        """The start (step 0, its own prior) into run.result; keep_best: the first best."""
        result = run.result
        result.start_eval = self.evaluate(run.ema, prior)
        result.eval_history.append((0, *result.start_eval))
        tqdm.write(f'start: held-out N-IoU {result.start_eval[0]:.3f} O-IoU '
                   f'{result.start_eval[1]:.3f} ({self.sampling.describe()}, new item from '
                   f'the {"induct image" if self.item == "induct" else "post-stow mask"})')
        self.offer(result.start_eval[0], 0, run.ema, prior)


def _evaluate_and_save(run: WorldTraining, held_out: HeldOut, step: int, last: bool,
                       seconds: Callable[[], float], recipe: Recipe, vae: MaskVAE,
                       out: str | os.PathLike | None) -> None:
    """Rank 0 after step: the held-out evaluation, then the checkpoint of step + 1 (the last
    one with keep_best: the best held-out EMA weights and their prior)."""
    result = run.result
    if held_out.held:
        niou, oiou = held_out.evaluate(run.ema)
        result.eval_history.append((step + 1, niou, oiou))
        tqdm.write(f'step {step + 1}: held-out N-IoU {niou:.3f} O-IoU {oiou:.3f} '
                   f'(cp+gravity N-IoU {result.baseline_n_iou:.3f}; '
                   f'{held_out.sampling.describe()})')
        held_out.offer(niou, step + 1, run.ema, held_out.placement)
    result.step = step + 1
    result.seconds = seconds()
    best, prior = held_out.best, held_out.placement
    if last and best is not None:        # keep_best: the best held-out weights
        run.ema.load_state_dict(best[2])
        prior = best[3]
    result.kept_step = best[1] if best is not None else step + 1
    if out is not None:
        save_checkpoint(checkpoint_dict(recipe, run.model, run.ema, vae, step + 1, run.opt,
                                        result, prior), out)


def train_world(train: list[LatentStow], held: list[Sample], recipe: Recipe, vae: MaskVAE, *,
                seed: int | None = None, device: str = 'cpu',
                out: str | os.PathLike | None = None,
                resume: dict[str, Any] | None = None,
                init: dict[str, torch.Tensor] | None = None, dist: DistInfo | None = None,
                progress: bool = True, placement: PlacementNet | None = None,
                precision: Precision | str = 'fp32',
                start_placement: PlacementNet | None = None) -> WorldResult:
    """Train ForestDiT (recipe.model) on latent stows with recipe.world's settings; rank 0
    evaluates on held (recipe.sampling, one sample) and writes out.

    :param seed: default recipe.seed.
    :param resume: a checkpoint dict of a previous run to continue from.
    :param init: ForestDiT weights (of recipe.model, float16 allowed) that the model and its
        EMA start from, with a fresh optimizer at step 0 (fine-tuning, `forest train
        --init`); resume, when given, takes precedence.
    :param placement: the learned placement prior the stows were encoded with (required
        when recipe.model.learned_prior); held-out evaluation and checkpoints use it.
    :param start_placement: the placement prior of the init checkpoint when the run trains
        with another one: the start (step 0) is evaluated, and with keep_best kept, with its
        own prior (the model the run started from, as it was served).
    :param precision: the forward passes' arithmetic (world/precision.py): under bf16
        autocast the loss, the gradients, the optimizer and the weights stay float32; the
        held-out evaluation runs at the same precision.
    """
    precision = (precision if isinstance(precision, Precision)
                 else resolve_precision(precision, device))
    dist, opt_cfg = dist or DistInfo(), recipe.world
    run = setup_training(recipe, seed=recipe.seed if seed is None else int(seed),
                         device=device, resume=resume, init=init, dist=dist)
    result = run.result
    if dist.is_main and held:
        result.baseline_n_iou = baseline_n_iou(held)
    held_out = HeldOut.of(recipe, held, vae, placement, precision)
    if dist.is_main and held and init is not None and resume is None:
        held_out.evaluate_start(run, start_placement if start_placement is not None
                                else placement)
    t0 = time.perf_counter()
    seen = 0
    bar = tqdm(range(run.start, run.iters), desc='world', dynamic_ncols=True,
               disable=not (progress and dist.is_main), initial=run.start, total=run.iters)
    for step in bar:
        if step >= run.iters:         # the time budget ended the run early
            break
        loss = train_step(run, train, step, recipe, device, precision)
        if opt_cfg.seconds > 0 and step + 1 == max(run.start + 1, opt_cfg.warmup):
            _fit_budget(run, step, opt_cfg, time.perf_counter() - t0, dist, device, bar)
        seen += run.batch_size * dist.world_size
        if step % 10 == 0 or step == run.iters - 1:
            value = float(loss.detach())
            result.loss_history.append((step, value))
            result.samples_per_s = seen / (time.perf_counter() - t0)
            bar.set_postfix(loss=f'{value:.4f}', samples_s=f'{result.samples_per_s:.1f}')
        every, last = opt_cfg.eval_every, step == run.iters - 1
        if dist.is_main and ((every and (step + 1) % every == 0) or last):
            _evaluate_and_save(run, held_out, step, last, lambda: time.perf_counter() - t0,
                               recipe, vae, out)
    result.step, result.seconds = run.iters, time.perf_counter() - t0
    held_out.say_kept()
    return result
