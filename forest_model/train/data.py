# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training data: samples from a stage-1 cache, held-out split, masks, latent stows."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.stage1.sample import Sample
from forest_model.world.batch import LatentStow
from forest_model.world.encode import StowMasks, encode_stows
from forest_model.world.placement import PlacementNet
from forest_model.world.vae import MaskVAE

__all__ = ['encode_samples', 'select_samples', 'slot_masks', 'split_holdout']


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
                  max_fraction: float = 0.1, min_train: int = 0
                  ) -> tuple[list[Sample], list[Sample]]:
    """(train, held-out) with about n_holdout samples held out (at most max_fraction of
    them, and never so many that fewer than min_train are left), whole bins at a time.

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
    limit = max(0, min(int(max_fraction * len(samples)), len(samples) - min_train))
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


def encode_samples(vae: MaskVAE, samples: Sequence[Sample], *, with_post: bool = True,
                   chunk: int = 64, placement: PlacementNet | None = None
                   ) -> list[LatentStow]:
    """The latent stows of stage-1 samples (world/encode.py; the VAE is frozen while the DiT
    trains, so every mask is encoded once; placement: the learned new-item prior)."""
    return encode_stows(vae, [StowMasks(s.pre_slots, s.pre_rgb, s.item, s.props, s.intent,
                                        s.post_slots if with_post else None)
                              for s in samples], chunk=chunk, placement=placement)
