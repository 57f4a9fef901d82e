# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Which confidence ranks FOREST's N-IoU? Validation stows predicted as foresight_node does.

    .venv/bin/python docs/experiments/2026-12-18-product-figures/confidence_study.py \
        forest_model/checkpoints/forest_cpu_j.pt VAL_CACHE 400 OUT.json

VAL_CACHE: `forest build-dataset` of `forest sim --events 1000 --seed 6000 --height 64`.
"""

import json
import sys

import numpy as np
from scipy.stats import spearmanr
import torch
from tqdm import tqdm

from forest_model.geometry import n_iou
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.sample import with_item
from forest_model.types import StowIntent
from forest_model.world.model import WorldModel
from forest_model.world.placement import placement_probabilities


def soft_iou(prob: np.ndarray, mask: np.ndarray) -> float:
    union = (mask + prob * (1 - mask)).sum()
    return float((prob * mask).sum() / max(union, 1e-6))


def main(ckpt: str, cache: str, n: int, out: str) -> None:
    torch.set_num_threads(1)
    model = WorldModel.load(ckpt)
    samples = with_item([s for s in SampleCache(cache)
                         if s.success and s.n_slots <= model.max_slots], 'induct')
    picks = np.random.default_rng(0).choice(len(samples), size=min(n, len(samples)),
                                            replace=False)
    rows = []
    for i in tqdm(picks):
        s = samples[int(i)]
        pred = model.predict(s.pre_slots, s.pre_rgb, s.item, s.props,
                             [StowIntent.from_vector(s.intent)])[0]
        (prior, unet), = placement_probabilities(model.placement,
                                                 [(s.pre_slots, s.item, s.intent)])
        mask = pred.slots[0].astype(np.float32)
        olds = [soft_iou(pred.prob[k], pred.slots[k].astype(np.float32))
                for k in range(1, len(pred.slots)) if pred.slots[k].any()]
        rows.append({
            'stow': s.stow_id, 'bin': s.bin_id, 'mode': s.mode,
            'n_iou': n_iou(pred.slots, s.post_slots),
            'agreement': soft_iou(pred.prob[0], mask),
            'unet_soft_iou': soft_iou(unet, mask),
            'unet_soft_iou_prior': soft_iou(unet, prior.astype(np.float32)),
            'unet_mean_inside': float((unet * mask).sum() / max(mask.sum(), 1)),
            'unet_peak': float(unet.max()),
            'blend': soft_iou((pred.prob[0] + unet) / 2, mask),
            'old_agreement': float(np.mean(olds)) if olds else 1.0,
            'at_prior': bool((pred.slots[0] == prior).all())})
    with open(out, 'w') as fh:
        json.dump(rows, fh)
    for mode in (0, 1):
        part = [r for r in rows if r['mode'] == mode]
        target = np.array([r['n_iou'] for r in part])
        at_prior = np.mean([r['at_prior'] for r in part])
        print(f'mode {mode}: {len(part)} stows, at prior {at_prior:.2f}')
        for key in ('agreement', 'unet_soft_iou', 'unet_soft_iou_prior', 'unet_mean_inside',
                    'unet_peak', 'blend', 'old_agreement'):
            rho = spearmanr([r[key] for r in part], target).statistic
            print(f'  {key:20s} {rho:+.3f}')


if __name__ == '__main__':
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4])
