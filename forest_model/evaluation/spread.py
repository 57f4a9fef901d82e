# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""How well can any model do on the simulator? The outcome spread of repeated stows.

The simulator adds execution noise that no observation shows (release error, release
angle; forest_model.sim.pymunk.world.PhysicsConfig). Replaying one stow several times from the same
pre-stow state (forest_model.sim.branch_outcomes) and scoring the outcomes against each
other gives two ceilings for the metrics of forest eval:

- ``pairwise``: the mean IoU of one outcome against another. A model that samples the true
  outcome distribution exactly scores this, in expectation, with one sample.
- ``medoid``: the outcome that agrees best with the others, scored against them. A point
  predictor can score about this much (it is a lower bound of the best fixed prediction).

Both are on the same stage-1 samples (matching included) as forest eval, next to
copy-paste + gravity scored against the same outcomes.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from functools import partial
import itertools

import numpy as np
from tqdm import tqdm

from forest_model.evaluation.metrics import MODE_NAMES
from forest_model.geometry import copy_paste_gravity, n_iou, o_iou
from forest_model.parallel import OrderedPool
from forest_model.sim.generate import SimConfig, branch_outcomes, simulate_bin
from forest_model.stage1.build import Stage1Config, build_sample
from forest_model.stage1.sample import Sample

__all__ = ['StowSpread', 'outcome_spread', 'spread_table', 'stow_spread']


@dataclass(frozen=True)
class StowSpread:
    """One stow replayed ``n`` times: its mode and the scores of each metric."""

    stow_id: str
    mode: int
    scores: dict[str, float]   # '{pairwise,medoid,cp_gravity}_{n_iou,o_iou}' -> value


_METRICS = {'n_iou': n_iou, 'o_iou': o_iou}


def stow_spread(samples: list[Sample]) -> StowSpread | None:
    """Scores of n >= 2 samples of one stow (same pre-state, different outcomes)."""
    samples = [s for s in samples if s.post_slots.shape == samples[0].post_slots.shape]
    if len(samples) < 2:
        return None
    scores = {}
    n = len(samples)
    cp = copy_paste_gravity(samples[0].pre_slots, samples[0].item, samples[0].intent)
    for name, metric in _METRICS.items():
        m = np.full((n, n), np.nan)
        for i, j in itertools.permutations(range(n), 2):
            m[i, j] = metric(samples[i].post_slots, samples[j].post_slots)
        if np.all(np.isnan(m[~np.eye(n, dtype=bool)])):   # no pre-existing items
            scores.update({f'pairwise_{name}': np.nan, f'medoid_{name}': np.nan,
                           f'cp_gravity_{name}': np.nan})
            continue
        per_row = np.nanmean(np.where(np.eye(n, dtype=bool), np.nan, m), axis=1)
        scores[f'pairwise_{name}'] = float(np.mean(per_row))
        scores[f'medoid_{name}'] = float(np.max(per_row))
        scores[f'cp_gravity_{name}'] = float(np.mean([metric(cp, s.post_slots)
                                                     for s in samples]))
    return StowSpread(samples[0].stow_id.rsplit('-b', 1)[0], int(samples[0].intent[0]),
                      scores)


def _bin_spreads(bin_index: int, *, seed: int, n: int, sim: SimConfig,
                 stage1: Stage1Config) -> list[StowSpread]:
    out = []
    for step in range(len(simulate_bin(seed, bin_index, sim))):
        built = [build_sample(ev, stage1) for ev in branch_outcomes(seed, bin_index, step, n,
                                                                     sim)]
        spread = stow_spread([s for s in built if isinstance(s, Sample)])
        if spread is not None:
            out.append(spread)
    return out


def outcome_spread(seed: int, bins: int, *, n: int = 4, sim: SimConfig | None = None,
                   stage1: Stage1Config | None = None, workers: int = 1,
                   progress: bool = True) -> list[StowSpread]:
    """Replay every stow of bins 0..bins-1 of ``seed`` n times and score the outcomes."""
    sim = sim or SimConfig()
    stage1 = stage1 or Stage1Config()
    if n < 2:
        raise ValueError(f'n: expected >= 2 outcomes per stow, got {n}')
    fn = partial(_bin_spreads, seed=int(seed), n=int(n), sim=sim, stage1=stage1)
    with OrderedPool(workers) as pool:
        chains = pool.imap(fn, range(bins))
        return [s for chain in tqdm(chains, total=bins, unit='bin', desc='outcome spread',
                                    disable=not progress) for s in chain]


def spread_table(spreads: list[StowSpread]) -> dict:
    """mode name -> {'stows': count, score name -> mean over stows (NaN-skipping)}."""
    by_mode: dict[str, list[StowSpread]] = defaultdict(list)
    for s in spreads:
        by_mode[MODE_NAMES[s.mode]].append(s)
    table = {}
    for mode, group in by_mode.items():
        keys = group[0].scores.keys()
        table[mode] = {'stows': len(group),
                       **{k: float(np.nanmean([g.scores[k] for g in group])) for k in keys}}
    return table
