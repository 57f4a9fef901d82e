# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Probe: choose the medoid sample among the sampled latents and decode only it, against the
shipped selection (decode every sample, keep-in-place, the medoid of the masks).

Each stow predicted alone at the checkpoint's sampling, the item read from the induct image
(what foresight_node does), both selections from the same sampled latents; N-IoU / O-IoU per
stow, the paired difference over bins, and the seconds of decoding + selection side by side.

  .venv/bin/python docs/experiments/2026-12-18-latent-medoid/latent_medoid.py CACHE [CACHE...]
      [--checkpoint PT] [--max-stows N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from tqdm import tqdm

from forest_model.checkpoints import default_world_model_path
from forest_model.evaluation.metrics import paired_bootstrap
from forest_model.geometry import n_iou, o_iou
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.sample import item_of
from forest_model.types import StowIntent
from forest_model.world.batch import collate
from forest_model.world.decode import latent_medoid, medoid_sample, resolve_labels
from forest_model.world.model import WorldModel


def both(model: WorldModel, sample, sampling) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The shipped selection's slots and the latent medoid's, and the seconds each spent
    after the sampling (decoding and selection)."""
    stows = model.encode(np.asarray(sample.pre_slots, bool), sample.pre_rgb,
                         item_of(sample, 'induct'), sample.props,
                         [StowIntent.from_vector(sample.intent)])
    n = sampling.samples
    gen = torch.Generator().manual_seed(int(sampling.seed))
    batch = collate(stows, max_slots=model.max_slots)
    s = batch.n_slots[0]
    with torch.no_grad():
        latents = model.sample_latents(batch, gen, sampling, n)          # (n * S, c, h, w)
        t0 = time.perf_counter()
        prob = model.decode_batch(latents, batch, stows, sampling.prior_decode, n).cpu()
        p = prob.unflatten(0, (n, s))
        model.keep_in_place(p, stows[0].prior_masks, sampling.snap_iou, sampling.new_snap_iou)
        labels = resolve_labels(p)
        slots = labels[:, None] == torch.arange(1, s + 1)[:, None, None]
        shipped = slots[medoid_sample(slots)].numpy()
        t1 = time.perf_counter()
        z = latents.unflatten(0, (n, s))
        best = latent_medoid(z)
        one = model.decode_batch(z[best], batch, stows, sampling.prior_decode, 1).cpu()[None]
        model.keep_in_place(one, stows[0].prior_masks, sampling.snap_iou,
                            sampling.new_snap_iou)
        lab = resolve_labels(one)[0]
        latent = (lab[None] == torch.arange(1, s + 1)[:, None, None]).numpy()
        t2 = time.perf_counter()
    return shipped, latent, t1 - t0, t2 - t1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('caches', nargs='+')
    ap.add_argument('--checkpoint', default=str(default_world_model_path()))
    ap.add_argument('--max-stows', type=int)
    ap.add_argument('--json')
    args = ap.parse_args(argv)
    model = WorldModel.load(args.checkpoint)
    sampling = model.sampling
    rows = []
    for path in args.caches:
        cache = SampleCache(path)
        todo = [s for s in cache if s.success and s.post_slots.shape[0] == s.n_slots
                and s.n_slots <= model.max_slots and s.induct_item is not None]
        todo = todo[:args.max_stows] if args.max_stows else todo
        for sample in tqdm(todo, desc=str(path)):
            a, b, ta, tb = both(model, sample, sampling)
            rows.append({'set': str(path), 'bin': sample.bin_id, 'mode': int(sample.mode),
                         'n': [n_iou(a, sample.post_slots), n_iou(b, sample.post_slots)],
                         'o': [o_iou(a, sample.post_slots), o_iou(b, sample.post_slots)],
                         'seconds': [ta, tb]})
    out = {'checkpoint': args.checkpoint, 'sampling': sampling.describe(), 'caches': args.caches}
    for mode, name in ((0, 'direct_insert'), (1, 'sweep_insert')):
        r = [x for x in rows if x['mode'] == mode]
        if not r:
            continue
        out[name] = {'count': len(r),
                     'n_iou': [float(np.mean([x['n'][k] for x in r])) for k in (0, 1)],
                     'o_iou': [float(np.nanmean([x['o'][k] for x in r])) for k in (0, 1)],
                     'latent_minus_shipped': paired_bootstrap([x['n'][1] for x in r],
                                                              [x['n'][0] for x in r],
                                                              [x['bin'] for x in r]),
                     'median_ms': [1e3 * float(np.median([x['seconds'][k] for x in r]))
                                   for k in (0, 1)]}
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
