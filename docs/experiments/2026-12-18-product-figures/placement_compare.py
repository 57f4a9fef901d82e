# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Two placement networks alone (one U-Net pass, old items copied) on the same stows, both
given the node's item: N-IoU per mode with a paired bootstrap over bins.

    .venv/bin/python docs/experiments/2026-12-18-product-figures/placement_compare.py \
        forest_model/checkpoints/forest_cpu_j.pt OTHER_PLACEMENT.pt VAL_CACHE OUT.json
"""

import json
import sys

import numpy as np
import torch

from forest_model.evaluation.metrics import paired_bootstrap
from forest_model.evaluation.predictors import baseline_predictors, placement_predictor
from forest_model.evaluation.runner import score_events
from forest_model.stage1.cache import SampleCache
from forest_model.train.cli import load_placement
from forest_model.world.model import WorldModel


def main(ckpt: str, other: str, cache: str, out: str) -> None:
    torch.set_num_threads(1)
    model = WorldModel.load(ckpt)
    samples = [s for s in SampleCache(cache) if s.success and s.n_slots <= model.max_slots]
    scored = score_events(samples, {
        'cp_gravity_node': baseline_predictors('induct')['cp_gravity'],
        'placement_shipped': placement_predictor(model.placement, item='induct'),
        'placement_other': placement_predictor(load_placement(other), item='induct')})
    bins = np.array([s.bin_id for s in scored.samples])
    modes = np.array(scored.modes)
    result = {}
    for mode, name in enumerate(('direct_insert', 'sweep_insert')):
        idx = np.flatnonzero(modes == mode)
        got = {m: np.array(scored.scores[m]['n_iou'])[idx] for m in scored.scores}
        result[name] = {'count': int(idx.size), **{m: float(v.mean()) for m, v in got.items()},
                        'difference': paired_bootstrap(got['placement_other'],
                                                       got['placement_shipped'], bins[idx])}
        print(name, json.dumps(result[name]))
    with open(out, 'w') as fh:
        json.dump(result, fh, indent=1)


if __name__ == '__main__':
    main(*sys.argv[1:5])
