# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Train the mask VAE on single slot masks (BCE + Dice + small KL)."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np
import torch
from tqdm import tqdm

from forest_model.train.recipes import VAERecipe
from forest_model.world.config import VAEConfig
from forest_model.world.vae import MaskVAE, mask_iou, vae_loss

__all__ = ['VAEResult', 'evaluate_vae', 'train_vae']


@dataclass
class VAEResult:
    vae: MaskVAE
    #: mean per-mask reconstruction IoU on held-out masks (posterior mean, logit > 0).
    iou: float
    #: the same on masks of at most 2 % of the grid (small items).
    iou_small: float
    #: (step, loss) pairs.
    history: list[tuple[int, float]] = field(default_factory=list)
    seconds: float = 0.0


@torch.no_grad()
def evaluate_vae(vae: MaskVAE, masks: np.ndarray, batch: int = 256) -> tuple[float, float]:
    """(mean IoU, mean IoU of small masks) of reconstructions of (N, R, R) masks."""
    vae.eval()
    ious = []
    for i in range(0, len(masks), batch):
        x = torch.from_numpy(masks[i:i + batch])
        mean, _ = vae.posterior(x)
        ious.append(mask_iou(vae.decode_raw(mean) > 0, x))
    iou = torch.cat(ious).numpy()
    small = masks.reshape(len(masks), -1).mean(1) <= 0.02
    return float(iou.mean()), float(iou[small].mean()) if small.any() else float('nan')


def train_vae(train_masks: np.ndarray, val_masks: np.ndarray, config: VAEConfig,
              recipe: VAERecipe | None = None, *, seed: int = 0, device: str = 'cpu',
              progress: bool = True) -> VAEResult:
    """Train a MaskVAE with recipe's settings (default VAERecipe()); returns it with its
    held-out IoU and fitted latent statistics.

    :param train_masks: (N, R, R) bool slot masks; augmented with horizontal flips.
    """
    recipe = recipe or VAERecipe()
    iters, batch_size = recipe.iters, recipe.batch_size
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    vae = MaskVAE(config).to(device)
    opt = torch.optim.Adam(vae.parameters(), lr=recipe.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / recipe.warmup) * (0.05 + 0.95 * 0.5 * (1 + math.cos(
            math.pi * min(s, iters) / iters))))
    data = torch.from_numpy(train_masks)
    history: list[tuple[int, float]] = []
    t0 = time.perf_counter()
    bar = tqdm(range(iters), desc='vae', disable=not progress, dynamic_ncols=True)
    vae.train()
    for step in bar:
        idx = torch.randint(0, len(data), (batch_size,), generator=gen)
        x = data[idx]
        flip = torch.rand(batch_size, generator=gen) < 0.5
        x = torch.where(flip[:, None, None], x.flip(-1), x).to(device)    # (B, R, R)
        logits, mean, logvar = vae(x, generator=None)
        loss, parts = vae_loss(logits, x, mean, logvar, recipe.kl_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % 10 == 0 or step == iters - 1:
            history.append((step, float(loss.detach())))
            rate = (step + 1) * batch_size / (time.perf_counter() - t0)
            bar.set_postfix(loss=f'{float(loss.detach()):.4f}', dice=f'{parts["dice"]:.3f}',
                            masks_s=f'{rate:.0f}')
    vae = vae.cpu()
    vae.fit_latent_stats(torch.from_numpy(train_masks[:4096]))
    iou, iou_small = evaluate_vae(vae, val_masks)
    return VAEResult(vae, iou, iou_small, history, time.perf_counter() - t0)
