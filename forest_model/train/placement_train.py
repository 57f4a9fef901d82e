# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Train the learned placement prior (world/placement.py): BCE + Dice on the new item's
post-stow mask, horizontal flips, AdamW with a one-cycle schedule."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
import time

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from forest_model.stage1.sample import Sample
from forest_model.train.recipes import PlacementRecipe
from forest_model.world.placement import (
    PlacementConfig,
    PlacementNet,
    placement_features,
    placement_mask,
)

__all__ = ['PlacementResult', 'evaluate_placement', 'stack_placement_data', 'train_placement']


@dataclass
class PlacementResult:
    net: PlacementNet
    #: (step, held-out new-item IoU by mode: direct, sweep) at every evaluation.
    eval_history: list[tuple[int, float, float]] = field(default_factory=list)
    #: (step, loss)
    loss_history: list[tuple[int, float]] = field(default_factory=list)
    #: copy-paste + gravity's new-item IoU on the held-out stows (direct, sweep).
    baseline: tuple[float, float] = (float('nan'), float('nan'))
    seconds: float = 0.0


def stack_placement_data(samples: Sequence[Sample]) -> tuple[torch.Tensor, torch.Tensor,
                                                               np.ndarray]:
    """(planes uint8 (N, F, R, R), new-item post masks bool (N, R, R), modes (N,))."""
    planes = np.stack([placement_features(s.pre_slots, s.item, s.intent) for s in samples])
    masks = np.stack([s.post_slots[0] for s in samples])
    modes = np.array([s.mode for s in samples], dtype=np.int64)
    return (torch.from_numpy(planes.astype(np.uint8)), torch.from_numpy(masks.astype(bool)),
            modes)


def _iou(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    inter = (pred & target).flatten(1).sum(1).float()
    union = (pred | target).flatten(1).sum(1).float()
    return torch.where(union > 0, inter / union.clamp(min=1), torch.ones_like(union))


def _by_mode(values: torch.Tensor, modes: np.ndarray) -> tuple[float, float]:
    v = values.numpy()
    return tuple(float(v[modes == m].mean()) if (modes == m).any() else float('nan')
                 for m in (0, 1))                                         # type: ignore


@torch.no_grad()
def evaluate_placement(net: PlacementNet, planes: torch.Tensor, masks: torch.Tensor,
                       modes: np.ndarray, chunk: int = 256) -> tuple[float, float]:
    """Mean new-item IoU of the U-Net's priors (predict_placements' masks) by mode (direct,
    sweep)."""
    net.eval()
    device = next(net.parameters()).device
    pred = torch.zeros_like(masks)
    for i in range(0, len(planes), chunk):
        probs = torch.sigmoid(net(planes[i:i + chunk].float().to(device))).cpu().numpy()
        cpg = planes[i:i + chunk, 1].numpy() > 0          # what predict_placements does
        pred[i:i + chunk] = torch.from_numpy(np.stack(
            [placement_mask(p, c, net.config.project) for p, c in zip(probs, cpg)]))
    return _by_mode(_iou(pred, masks), modes)


def train_placement(train: Sequence[Sample], held: Sequence[Sample], config: PlacementConfig,
                    recipe: PlacementRecipe, *, seed: int = 0, device: str = 'cpu',
                    progress: bool = True, init: PlacementNet | None = None
                    ) -> PlacementResult:
    """Train a PlacementNet on the training stows; evaluate on held every recipe.eval_every
    steps and at the end.

    :param init: start from this network's weights (fine-tuning; its config is used, but
        for ``config.project``).
    """
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    planes, masks, _ = stack_placement_data(train)
    held_data = stack_placement_data(held) if held else None
    # fine-tuning keeps the start's sizes; how its mask is read is the config's
    net = PlacementNet(config if init is None else replace(init.config, project=config.project))
    if init is not None:
        net.load_state_dict(init.state_dict())
    net = net.to(device)
    opt = torch.optim.AdamW(net.parameters(), lr=recipe.lr, weight_decay=recipe.weight_decay)
    # OneCycleLR divides by (warm-up steps - 1): a warm-up of exactly one step is moved to two.
    warm = recipe.warmup_fraction
    if abs(warm * recipe.iters - 1.0) < 1e-6:
        warm = min(0.5, 2.0 / recipe.iters)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, recipe.lr, total_steps=recipe.iters,
                                                pct_start=warm)
    result = PlacementResult(net)
    if held_data is not None:
        result.baseline = _by_mode(_iou(held_data[0][:, 1].bool(), held_data[1]),
                                   held_data[2])
    t0 = time.perf_counter()
    bar = tqdm(range(recipe.iters), desc='placement', disable=not progress, dynamic_ncols=True)
    for step in bar:
        net.train()
        idx = torch.randint(0, len(planes), (recipe.batch_size,), generator=gen)
        x, y = planes[idx].float(), masks[idx].float()
        flip = torch.rand(recipe.batch_size, generator=gen) < 0.5   # physics is mirror-free
        x = torch.where(flip[:, None, None, None], x.flip(-1), x).to(device)
        y = torch.where(flip[:, None, None], y.flip(-1), y).to(device)
        logits = net(x)
        prob = torch.sigmoid(logits)
        inter = (prob * y).flatten(1).sum(1)
        dice = 1 - (2 * inter + 1) / (prob.flatten(1).sum(1) + y.flatten(1).sum(1) + 1)
        loss = F.binary_cross_entropy_with_logits(logits, y) + dice.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % 10 == 0 or step == recipe.iters - 1:
            result.loss_history.append((step, float(loss.detach())))
            bar.set_postfix(loss=f'{float(loss.detach()):.4f}')
        last = step == recipe.iters - 1
        if held_data is not None and ((recipe.eval_every and (step + 1) % recipe.eval_every
                                       == 0) or last):
            direct, sweep = evaluate_placement(net, *held_data)
            result.eval_history.append((step + 1, direct, sweep))
            tqdm.write(f'step {step + 1}: held-out new-item IoU {direct:.3f} direct / '
                       f'{sweep:.3f} sweep (copy-paste + gravity {result.baseline[0]:.3f} / '
                       f'{result.baseline[1]:.3f})')
    result.net = net.cpu().eval()
    result.seconds = time.perf_counter() - t0
    return result
