# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""StowBatch: a packed mini-batch of stows in latent space, and its collate from arrays."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

__all__ = ['LatentStow', 'StowBatch', 'collate']


@dataclass
class LatentStow:
    """One stow with its masks already encoded by the mask VAE (normalized latents).

    S slots; slot 0 is the new item. ``post`` is None at inference.
    """

    pre: np.ndarray            # (S - 1, c, h, w) float32: pre-existing slots 1..S-1
    item: np.ndarray           # (c, h, w) float32: canonical new-item mask
    rgb: np.ndarray            # (R, R, 3) uint8
    props: np.ndarray          # (6,) float32
    intent: np.ndarray         # (9,) float32, StowIntent.as_vector()
    post: np.ndarray | None = None   # (S, c, h, w) float32
    #: (c, h, w) float32: latent of the new item's prior placement (world/prior.py).
    prior0: np.ndarray | None = None
    #: (S, R, R) bool, inference only: the slot priors as masks (slot 0 the new item's
    #: prior placement, slot k its pre-stow mask), for prior-corrected decoding (model.py).
    prior_masks: np.ndarray | None = None
    #: (R, R) float32, inference only: the learned placement prior's probabilities of the
    #: new item (world/placement.py), for the prediction's confidence; None without one.
    prior_prob: np.ndarray | None = None

    @property
    def n_slots(self) -> int:
        return int(self.pre.shape[0]) + 1


@dataclass
class StowBatch:
    """B stows packed slot-major: the slots of stow 0, then those of stow 1, ...

    ``n_slots`` is sorted ascending by ``collate`` so equal-length stows are adjacent.
    """

    n_slots: tuple[int, ...]
    pre: torch.Tensor          # (sum(S) - B, c, h, w)
    item: torch.Tensor         # (B, c, h, w)
    rgb: torch.Tensor          # (B, 3, R, R) float in [0, 1]
    props: torch.Tensor        # (B, 6)
    intent: torch.Tensor       # (B, 9)
    post_ids: torch.Tensor     # (sum(S),) instance-embedding index of each post slot
    pre_ids: torch.Tensor      # (sum(S) - B,) the same indexes for the pre slots
    post: torch.Tensor | None = None   # (sum(S), c, h, w)
    prior0: torch.Tensor | None = None  # (B, c, h, w)
    #: order[j] = index, in the stows given to collate, of the batch's stow j.
    order: tuple[int, ...] = ()

    @property
    def size(self) -> int:
        return len(self.n_slots)

    def slot_prior(self) -> torch.Tensor:
        """(sum S, c, h, w) prior latent of every post slot, packed like ``post``.

        Slot k >= 1: its pre-stow latent; slot 0: ``prior0`` (the new item's
        copy-paste+gravity placement, world/prior.py), zeros when the batch has none.
        """
        counts = torch.tensor(self.n_slots, device=self.pre.device)
        first = torch.cumsum(counts, 0) - counts                          # slot 0 of each stow
        prior = self.pre.new_zeros((int(counts.sum()), *self.item.shape[1:]))
        keep = torch.ones(prior.shape[0], dtype=torch.bool, device=prior.device)
        keep[first] = False
        prior[keep] = self.pre                                            # (sum S, c, h, w)
        if self.prior0 is not None:
            prior[first] = self.prior0                                    # new-item placement
        return prior

    def repeat_index(self, repeats: int) -> torch.Tensor:
        """(sum S * repeats,) index into the packed slots that runs every stow ``repeats``
        times (the samples of one candidate): stow by stow, each stow's slots once per
        repeat, so the copies of a stow are adjacent."""
        counts = torch.tensor(self.n_slots)
        first = torch.cumsum(counts, 0) - counts
        return torch.cat([torch.arange(f, f + c).repeat(repeats)
                          for f, c in zip(first.tolist(), self.n_slots)])

    def to(self, device: torch.device | str) -> StowBatch:
        moved = {k: (v.to(device) if isinstance(v, torch.Tensor) else v)
                 for k, v in self.__dict__.items()}
        return replace(self, **moved)


def collate(stows: Sequence[LatentStow], *, max_slots: int,
            generator: torch.Generator | None = None) -> StowBatch:
    """Pack stows (sorted by slot count) into one StowBatch.

    With a generator (training), the instance embeddings of the pre-existing slots are a
    random draw without replacement from 1..max_slots-1, the same draw for pre and post:
    this is the paper's slot shuffling. Without one (inference), slot k gets embedding k.
    """
    order = sorted(range(len(stows)), key=lambda i: stows[i].n_slots)
    stows = [stows[i] for i in order]
    post_ids, pre_ids = [], []
    for s in stows:
        if s.n_slots > max_slots:
            raise ValueError(f'n_slots: {s.n_slots} exceeds max_slots={max_slots}')
        if generator is None:
            ids = torch.arange(1, s.n_slots)
        else:
            ids = torch.randperm(max_slots - 1, generator=generator)[:s.n_slots - 1] + 1
        pre_ids.append(ids)
        post_ids.append(torch.cat([torch.zeros(1, dtype=torch.long), ids]))
    has_post = all(s.post is not None for s in stows)
    has_prior = all(s.prior0 is not None for s in stows)
    c_shape = stows[0].item.shape
    pre = [s.pre for s in stows if len(s.pre)]
    return StowBatch(
        n_slots=tuple(s.n_slots for s in stows),
        pre=torch.from_numpy(np.concatenate(pre)) if pre else torch.zeros((0, *c_shape)),
        item=torch.from_numpy(np.stack([s.item for s in stows])),
        rgb=torch.from_numpy(np.stack([s.rgb for s in stows])).permute(0, 3, 1, 2).float()
        / 255.0,
        props=torch.from_numpy(np.stack([s.props for s in stows]).astype(np.float32)),
        intent=torch.from_numpy(np.stack([s.intent for s in stows]).astype(np.float32)),
        post_ids=torch.cat(post_ids),
        pre_ids=torch.cat(pre_ids),
        post=torch.from_numpy(np.concatenate([s.post for s in stows])) if has_post else None,
        prior0=torch.from_numpy(np.stack([s.prior0 for s in stows])) if has_prior else None,
        order=tuple(order),
    )
