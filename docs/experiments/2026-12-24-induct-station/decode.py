# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""How the learned placement prior's mask is decoded, per world: the new-item IoU of the
prior alone (what FOREST's new item follows, docs/experiments/2026-12-15-learned-placement-
prior.md) on a stage-1 cache of a validation seed, at the product protocol (the induct
station's item), for each way of turning the U-Net's probabilities into a mask.

    python docs/experiments/2026-12-24-induct-station/decode.py CHECKPOINT CACHE [CACHE ...]
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from forest_model.stage1.cache import SampleCache
from forest_model.world.placement import (
    placement_features,
    placement_from_dict,
    project_to_item,
)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def variants(prob: np.ndarray, cpg: np.ndarray) -> dict[str, np.ndarray]:
    projected = project_to_item(prob, cpg)
    if projected is None:
        projected = cpg
    out = {'threshold 0.5': prob > 0.5, 'projected': projected}
    for t in (0.3, 0.5):
        out[f'projected & p>{t}'] = projected & (prob > t)
    for t in (0.4, 0.6):
        out[f'threshold {t}'] = prob > t
    return {k: (v if v.any() else cpg) for k, v in out.items()}


def main(checkpoint: str, *caches: str) -> None:
    ck = torch.load(checkpoint, weights_only=True, map_location='cpu')
    net = placement_from_dict(ck['placement'])
    for path in caches:
        cache = SampleCache(path)
        scores: dict[tuple[int, str], list[float]] = {}
        for s in cache:
            planes = placement_features(s.pre_slots, s.induct_item, s.intent)
            with torch.no_grad():
                prob = torch.sigmoid(net(torch.from_numpy(planes[None])))[0].numpy()
            mode = int(s.intent[0] >= 0.5)
            for name, mask in variants(prob, planes[1] > 0.5).items():
                scores.setdefault((mode, name), []).append(iou(mask, s.post_slots[0]))
        print(f'\n{path} ({len(cache)} stows): new-item IoU of the placement prior')
        names = sorted({n for _, n in scores})
        print('| decoding | direct | sweep |\n|---|---|---|')
        for n in names:
            print(f'| {n} | {np.mean(scores[0, n]):.3f} | {np.mean(scores[1, n]):.3f} |')


if __name__ == '__main__':
    main(*sys.argv[1:])
