# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""From sampled slot latents to slot masks, a label image, occupancy and a confidence."""

from __future__ import annotations

import torch

__all__ = ['confidence', 'latent_medoid', 'medoid_sample', 'resolve_labels']


def resolve_labels(prob: torch.Tensor, threshold: float = 0.5) -> torch.Tensor:
    """(..., S, R, R) slot probabilities -> (..., R, R) labels: 0 background, k + 1 slot k.

    Overlaps go to the most probable slot (argmax over the slot logits); a pixel is occupied
    when that slot's probability reaches threshold.
    """
    best, idx = prob.max(dim=-3)                                   # (..., R, R)
    return torch.where(best >= threshold, idx + 1, torch.zeros_like(idx))


def confidence(prob_new: torch.Tensor, mask_new: torch.Tensor) -> torch.Tensor:
    """Soft IoU of an occupancy probability map of the new item to its final mask.

    WorldModel gives it the learned placement prior's probabilities where the model has one
    (a U-Net unsure where the item goes spreads them, and a mask away from their mass scores
    low: on validation this ranks the N-IoU, the samples' agreement does not on direct
    inserts, whose samples mostly return the prior), else the samples' mean occupancy
    (samples that disagree, or a decoder unsure of the boundary, pull it below 1). 0 when
    no new item is predicted. (..., R, R) -> (...).
    """
    m = mask_new.float()
    inter = (prob_new * m).flatten(-2).sum(-1)
    union = (m + prob_new * (1 - m)).flatten(-2).sum(-1)
    return torch.where(union > 0, inter / union.clamp_min(1e-6), torch.zeros_like(union))


def medoid_sample(slots: torch.Tensor) -> int:
    """(n, S, R, R) bool samples of one stow -> index of the sample that agrees best with the
    others: the largest summed agreement, new-item IoU + mean pre-existing-item IoU (an
    empty pair counts 1), over the other samples.

    The minimum-Bayes-risk choice under the N-IoU + O-IoU loss: it returns one physically
    consistent outcome (no blend of two) and favours the likeliest one. Ties go to the
    first sample, so with n <= 2 it is sample 0.
    """
    n, s = slots.shape[:2]
    if n < 3:
        return 0
    f = slots.flatten(2).transpose(0, 1).float()                           # (S, n, P)
    inter = f @ f.transpose(1, 2)                 # (S, n, n) pixel counts, exact in float32
    area = f.sum(-1)
    union = area[:, :, None] + area[:, None, :] - inter
    iou = torch.where(union > 0, inter / union.clamp_min(1.0), torch.ones_like(union))
    agree = iou[0] + (iou[1:].mean(0) if s > 1 else 0.0)                   # (n, n)
    agree.fill_diagonal_(0.0)
    return int(torch.argmax(agree.sum(1)))    # the first of equal maxima


def latent_medoid(latents: torch.Tensor) -> int:
    """(n, S, c, h, w) sampled latents of one stow -> index of the sample closest to the
    others: the least summed squared distance over every slot, in float64. Ties go to the
    first sample. What a direct insert keeps without decoding its samples (WorldModel)."""
    z = latents.flatten(1).double()
    return int(torch.argmin(torch.cdist(z, z).pow(2).sum(1)))
