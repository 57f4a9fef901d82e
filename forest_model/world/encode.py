# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The stow encoder of training and serving: masks -> VAE latents and slot priors."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from forest_model.world.batch import LatentStow
from forest_model.world.placement import PlacementNet, placement_probabilities
from forest_model.world.prior import new_item_prior
from forest_model.world.vae import MaskVAE

__all__ = ['StowMasks', 'encode_stows']


@dataclass(frozen=True)
class StowMasks:
    """One stow to encode, on the model grid (R x R)."""

    pre_slots: np.ndarray                 # (S, R, R) bool; slot 0 (the new item) empty
    pre_rgb: np.ndarray                   # (R, R, 3) uint8
    item: np.ndarray                      # (R, R) bool canonical new-item mask
    props: np.ndarray                     # (6,) property bits
    intent: np.ndarray                    # (9,) StowIntent.as_vector()
    post_slots: np.ndarray | None = None  # (S, R, R) bool, training only


@torch.no_grad()
def encode_stows(vae: MaskVAE, stows: Sequence[StowMasks], *, prior_masks: bool = False,
                 chunk: int = 64, placement: PlacementNet | None = None) -> list[LatentStow]:
    """One LatentStow per stow: latents of the pre-existing slots, the item, the new item's
    prior placement (copy-paste + gravity, world/prior.py, or the learned placement prior of
    world/placement.py when placement is given) and, where given, the post slots.

    Stows that share their pre_slots and item arrays (the K candidate intents of one
    request) encode them once.

    :param prior_masks: also keep the slot priors as masks (LatentStow.prior_masks), which
        prior-corrected decoding needs at inference; training leaves them out (memory).
    :param chunk: stows per VAE call.
    """
    vae.eval()
    device = next(vae.parameters()).device
    out: list[LatentStow] = []
    for start in range(0, len(stows), chunk):
        part = stows[start:start + chunk]
        masks, rows = [], []                      # rows[i] = (pre, item, prior0, post) offsets
        shared: dict[tuple[int, int], tuple[int, int]] = {}
        n = 0
        learned = (placement_probabilities(placement, [(s.pre_slots, s.item, s.intent)
                                                       for s in part], chunk=chunk)
                   if placement is not None else None)
        for j, s in enumerate(part):
            key = (id(s.pre_slots), id(s.item))
            if key not in shared:
                shared[key] = (n, n + len(s.pre_slots) - 1)
                masks += [s.pre_slots[1:], s.item[None]]
                n += len(s.pre_slots)
            prior = (learned[j][0] if learned is not None
                     else new_item_prior(s.pre_slots, s.item, s.intent))
            masks.append(prior[None])
            post = None
            if s.post_slots is not None:
                masks.append(s.post_slots)
                post = n + 1
            n_post = len(s.post_slots) if s.post_slots is not None else 0
            rows.append((*shared[key], n, post, n_post, prior,
                         learned[j][1] if learned is not None and prior_masks else None))
            n += 1 + n_post
        flat = torch.from_numpy(np.concatenate(masks).astype(np.float32)).to(device)
        z = vae.encode(flat).float().cpu().numpy()                        # (n, c, h, w)
        for s, (pre, item, prior0, post, n_post, prior, prob) in zip(part, rows):
            out.append(LatentStow(
                z[pre:item], z[item], s.pre_rgb, np.asarray(s.props, np.float32),
                np.asarray(s.intent, np.float32),
                post=z[post:post + n_post] if post is not None else None, prior0=z[prior0],
                prior_masks=np.concatenate([prior[None], s.pre_slots[1:]])
                if prior_masks else None, prior_prob=prob))
    return out
