# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The slot-aligned training and evaluation sample: the contract between stage 1 and the model."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

__all__ = ['ITEM_SOURCES', 'Sample', 'item_of', 'with_item']


@dataclass
class Sample:
    """One stow event at model resolution R, slot-aligned (paper section 3.2).

    Slot 0 is the new item (all zeros in ``pre_slots``); slot k >= 1 is the same physical
    pre-existing item before and after the stow. S = N_pre + 1 slots.

    Masks are square R x R grids covering the bin opening (x: left wall -> right wall,
    y: top of the opening -> floor), so the pixel aspect depends on the bin size.
    """

    stow_id: str
    bin_id: str
    stamp_ns: int
    #: stow_id of the previous stow into the same bin ('' when first in its chain).
    chain_prev: str
    #: 0-based position of this stow in its chain (bin id + time order).
    chain_step: int
    #: StowIntent.as_vector(): [mode, place x1 y1 x2 y2, sweep x1 y1 x2 y2], float32 (9,).
    intent: np.ndarray
    #: ItemProps.as_array(), float32 (6,).
    props: np.ndarray
    #: (S, R, R) bool; pre_slots[0] is all False.
    pre_slots: np.ndarray
    #: (S, R, R) bool; post_slots[0] is the new item. Empty (0, R, R) when unknown.
    post_slots: np.ndarray
    #: (R, R, 3) uint8 pre-stow RGB resized to the model grid.
    pre_rgb: np.ndarray
    #: (R, R) bool canonical new-item mask (centred, principal axis upright, bin pixel scale)
    #: derived from its post-stow mask: the paper's proxy for the item (its appendix), which
    #: no node has before the stow.
    item: np.ndarray
    #: (R, R, 3) uint8 induct image of the item, resized into the canonical canvas and aligned
    #: with ``induct_item`` (used to synthesize post-stow RGB in multi-stow rollout).
    induct_rgb: np.ndarray
    bin_width_m: float
    bin_height_m: float
    lo_before_m: float
    lo_after_m: float
    success: bool = True
    #: (R, R) bool canonical new-item mask read from the induct image exactly as
    #: foresight_node reads it (stage1.canonical.item_from_induct with the cache's
    #: Stage1Config); None only for samples built by hand.
    induct_item: np.ndarray | None = None

    @property
    def mode(self) -> int:
        """0 = direct insert, 1 = sweep insert."""
        return int(round(float(self.intent[0])))

    @property
    def n_slots(self) -> int:
        return int(self.pre_slots.shape[0])

    @property
    def dlo_m(self) -> float:
        return self.lo_after_m - self.lo_before_m


#: Where the new item's mask comes from: 'induct' (the induct image, what foresight_node has
#: before a stow) or 'post' (the post-stow mask canonicalized, the paper's proxy).
ITEM_SOURCES = ('induct', 'post')


def item_of(sample: Sample, source: str) -> np.ndarray:
    """The sample's (R, R) bool new-item mask from ``source`` (ITEM_SOURCES)."""
    if source == 'post':
        return sample.item
    if source != 'induct':
        raise ValueError(f'item source: expected one of {ITEM_SOURCES}, got {source!r}')
    if sample.induct_item is None:
        raise ValueError(f'{sample.stow_id}: no induct item (a sample cache of version >= 2 '
                         'has one; rebuild it)')
    return sample.induct_item


def with_item(samples: Iterable[Sample], source: str) -> list[Sample]:
    """The samples with ``item`` taken from ``source``: what a model trained or scored on
    them sees as the new item ('post': unchanged)."""
    if source == 'post':
        return list(samples)
    return [replace(s, item=item_of(s, source)) for s in samples]
