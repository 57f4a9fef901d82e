# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training data: samples from a stage-1 cache, held-out split, masks, latent stows."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import replace

import numpy as np
import torch

from forest_model.errors import InvalidInputError
from forest_model.stage1.sample import Sample
from forest_model.world.batch import LatentStow
from forest_model.world.prior import geometry_masks, new_item_prior
from forest_model.world.vae import MaskVAE

__all__ = ['encode_stows', 'mirror_sample', 'select_samples', 'slot_masks', 'split_holdout']


def select_samples(samples: Iterable[Sample], *, resolution: int, max_slots: int,
                   modes: Sequence[int] = (0, 1)) -> list[Sample]:
    """Successful samples of the given modes with known post state and <= max_slots slots."""
    out = []
    for s in samples:
        if s.pre_rgb.shape[0] != resolution:
            raise InvalidInputError(f'cache: resolution {s.pre_rgb.shape[0]} != model '
                                    f'resolution {resolution} (stow {s.stow_id})')
        if (s.success and s.mode in modes and s.post_slots.shape[0] == s.n_slots
                and s.n_slots <= max_slots):
            out.append(s)
    return out


def split_holdout(samples: list[Sample], n_holdout: int, seed: int,
                  max_fraction: float = 0.1) -> tuple[list[Sample], list[Sample]]:
    """(train, held-out) with about n_holdout samples held out (at most max_fraction of
    them), whole bins at a time.

    Consecutive stows of one bin share states (a stow's post state is the next one's pre
    state), so holding out single stows lets their outcomes into training: 43 of the 48
    held-out stows of the shipped recipe had their bin in the training set, and that
    held-out figure put two runs 0.06 above the shipped model that were at most 0.014 above
    it on an unseen seed (docs/results/README.md). Bins are drawn in random order until
    n_holdout is reached; a bin that would take the held-out set past max_fraction is
    skipped. When no bin fits (a dataset of one or two long chains), the latest stows (by
    time stamp) are held out instead, so only the stow at the boundary shares a state with
    training.
    """
    limit = int(max_fraction * len(samples))
    cap = min(n_holdout, limit) if n_holdout > 0 else 0
    bins: dict[str, list[int]] = {}
    for i, s in enumerate(samples):
        bins.setdefault(s.bin_id, []).append(i)
    names = sorted(bins)
    held: set[int] = set()
    for k in np.random.default_rng(seed).permutation(len(names)):
        if len(held) >= cap:
            break
        members = bins[names[k]]
        if len(held) + len(members) <= limit:
            held.update(members)
    if cap and not held:
        latest = sorted(range(len(samples)), key=lambda i: samples[i].stamp_ns)
        held = set(latest[-cap:])
    return ([s for i, s in enumerate(samples) if i not in held],
            [s for i, s in enumerate(samples) if i in held])


def slot_masks(samples: Iterable[Sample]) -> np.ndarray:
    """Every non-empty slot mask and canonical item mask -> (N, R, R) bool."""
    masks = []
    for s in samples:
        masks.extend(m for m in s.pre_slots[1:] if m.any())
        masks.extend(m for m in s.post_slots if m.any())
        masks.append(s.item)
    return np.stack(masks)


def mirror_sample(s: Sample) -> Sample:
    """The left-right mirror image of a stow: masks, images and boxes flipped about the bin's
    vertical centre line (x -> 1 - x). Gravity, the walls, the packing rule of the simulated
    robot and the sweep are symmetric under it, so the mirror is a stow that could happen.
    """
    intent = s.intent.astype(np.float32).copy()
    for x1, x2 in ((1, 3), (5, 7)):
        if intent[x1] != 0.0 or intent[x2] != 0.0:          # (all zeros: no sweep box)
            intent[x1], intent[x2] = 1.0 - intent[x2], 1.0 - intent[x1]
    return replace(
        s, stow_id=f'{s.stow_id}-mirror', chain_prev='', intent=intent,
        pre_slots=np.ascontiguousarray(s.pre_slots[:, :, ::-1]),
        post_slots=np.ascontiguousarray(s.post_slots[:, :, ::-1]),
        pre_rgb=np.ascontiguousarray(s.pre_rgb[:, ::-1]),
        item=np.ascontiguousarray(s.item[:, ::-1]),
        induct_rgb=np.ascontiguousarray(s.induct_rgb[:, ::-1]))


@torch.no_grad()
def encode_stows(vae: MaskVAE, samples: Sequence[Sample], *, with_post: bool = True,
                 geometry: bool = False, chunk: int = 64) -> list[LatentStow]:
    """Encode every mask of every sample once (the VAE is frozen while the DiT trains).

    :param geometry: also attach the pixel maps of config.geometry_map (LatentStow.geometry).
    """
    vae.eval()
    out: list[LatentStow] = []
    for start in range(0, len(samples), chunk):
        part = samples[start:start + chunk]
        priors = [new_item_prior(s.pre_slots, s.item, s.intent) for s in part]
        masks = np.concatenate([np.concatenate([
            s.pre_slots[1:], s.item[None], prior[None], s.post_slots])
            for s, prior in zip(part, priors)]).astype(np.float32)
        z = vae.encode(torch.from_numpy(masks)).numpy()            # (sum, c, h, w)
        k = 0
        for s, prior in zip(part, priors):
            n = s.n_slots
            pre, item, prior0 = z[k:k + n - 1], z[k + n - 1], z[k + n]
            post = z[k + n + 1:k + 2 * n + 1]
            k += 2 * n + 1
            out.append(LatentStow(pre, item, s.pre_rgb, s.props.astype(np.float32),
                                  s.intent.astype(np.float32), post if with_post else None,
                                  prior0=prior0,
                                  post_mask0=s.post_slots[0].astype(bool) if with_post
                                  else None,
                                  geometry=geometry_masks(s.pre_slots, prior) if geometry
                                  else None))
    return out
