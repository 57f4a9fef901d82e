# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One calling convention for every post-state predictor the evaluation scores."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from forest_model.geometry import copy_paste, copy_paste_gravity
from forest_model.stage1.sample import Sample, item_of
from forest_model.types import StowIntent
from forest_model.world.model import WorldModel
from forest_model.world.placement import PlacementNet, predict_placements
from forest_model.world.sampling import SamplingConfig

__all__ = ['Predictor', 'Request', 'baseline_predictors', 'forest_predictor',
           'placement_predictor']

#: (pre_slots (S, R, R) bool, pre_rgb (R, R, 3) uint8, the event's Sample for its item,
#: properties and intent).
Request = tuple[np.ndarray, np.ndarray, Sample]
#: A batch of requests -> predicted post slots, (S, R, R) bool each.
Predictor = Callable[[Sequence[Request]], list[np.ndarray]]


def baseline_predictors(item: str = 'post') -> dict[str, Predictor]:
    """copy_paste and cp_gravity (they ignore the RGB) on the new item from ``item``
    (stage1.sample.ITEM_SOURCES)."""
    return {
        'copy_paste': lambda reqs: [copy_paste(p, item_of(s, item), s.intent)
                                    for p, _, s in reqs],
        'cp_gravity': lambda reqs: [copy_paste_gravity(p, item_of(s, item), s.intent)
                                    for p, _, s in reqs],
    }


def forest_predictor(model: WorldModel, sampling: SamplingConfig | None = None, *,
                     item: str = 'post', as_node: bool = False, chunk: int = 16,
                     confidences: dict[str, float] | None = None) -> Predictor:
    """Wrap forest_model.world.model.WorldModel.predict_many (packed batches of stows).

    :param sampling: default the model's (its checkpoint's).
    :param item: where the new item comes from (stage1.sample.ITEM_SOURCES): 'induct' is
        what foresight_node sees.
    :param as_node: predict each stow alone with the sampling's own seed, the call
        foresight_node makes for a stow (predict_many packs stows and seeds each chunk
        afresh, which draws other noise).
    :param confidences: when given, receives each prediction's confidence by stow_id.
    """
    def predict(reqs: Sequence[Request]) -> list[np.ndarray]:
        batch = [(np.asarray(p, dtype=bool), rgb, item_of(s, item), s.props,
                  StowIntent.from_vector(s.intent)) for p, rgb, s in reqs]
        if as_node:
            preds = [model.predict(*one[:4], [one[4]], sampling=sampling)[0] for one in batch]
        else:
            preds = model.predict_many(batch, sampling=sampling, chunk=chunk)
        if confidences is not None:
            confidences.update({s.stow_id: float(pred.confidence)
                                for (_, _, s), pred in zip(reqs, preds)})
        return [np.asarray(pred.slots, dtype=bool) for pred in preds]
    return predict


def placement_predictor(net: PlacementNet, *, item: str = 'post') -> Predictor:
    """A world model's learned placement prior on its own (world/placement.py): the new item
    where the U-Net puts it, every pre-existing item copied; what the diffusion starts from."""
    def predict(reqs: Sequence[Request]) -> list[np.ndarray]:
        placed = predict_placements(net, [(np.asarray(p, dtype=bool), item_of(s, item),
                                           s.intent) for p, _, s in reqs])
        out = []
        for (p, _, _), mask in zip(reqs, placed):
            post = np.asarray(p, dtype=bool).copy()
            post[0] = mask
            out.append(post)
        return out
    return predict
