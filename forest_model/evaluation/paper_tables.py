# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The paper's tables computed: every model and baseline scored on the same stows, and each
claim of the paper judged (`forest paper-tables`; paper_tables_report writes them).

From the shipped FOREST-J and the variants `forest pipeline --recipe ablations` trains
(FOREST-DI, FOREST-SI, FOREST-J w/o RGB, w/o Prop, w/o both, the paper's architecture, and a
FOREST-J trained alike as their reference), on the same stows and at each protocol (paper:
one sample of 50 steps from pure noise, plain decoding; product: each checkpoint's sampling
config):

- Table 1, post-stow IoU by mode, size and difficulty (CP, CP+G, DI / SI, J);
- the ablation table on conditioning (J, w/o RGB, w/o Prop, w/o both);
- the architecture table (the paper's architecture vs the cpu one at equal budget);
- Table 2 and Figure 4, DLO MAE over GT masks and the regressions;
- the multi-stow table (teacher forcing, rollout with synthesized RGB, with real RGB, the
  DI + SI column);
- the appendix figures: copy-paste N-IoU per mode, item sizes, multi-step rollouts;
- every paper claim with "reproduced / not reproduced / opposite", decided by a paired
  95 % bootstrap over bins (stows of one bin are resampled together; multi-stow: chains).

Paper numbers are from forest_paper.tex. Its ablation table is of FOREST-DI on direct
inserts; ours ablates FOREST-J and reports both modes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from forest_model.dlo import DloPredictor
from forest_model.errors import InvalidInputError
from forest_model.evaluation.metrics import (
    DIFFICULTY_BUCKETS,
    MODE_NAMES,
    difficulty_bucket,
    paired_bootstrap,
)
from forest_model.evaluation.multistow import build_chains, rollout_chains
from forest_model.evaluation.predictors import Predictor, baseline_predictors, forest_predictor
from forest_model.evaluation.runner import Scored, dlo_table, score_events
from forest_model.stage1.sample import Sample
from forest_model.train.recipes import ABLATION_RECIPES, ABLATIONS
from forest_model.world.model import WorldModel
from forest_model.world.sampling import PAPER_SAMPLING

__all__ = ['LABELS', 'PAPER_EXTRA', 'SHIPPED', 'VARIANTS', 'Rollouts', 'claims', 'compute',
           'model_predictors', 'variant_file']

#: the variants (train/recipes.ABLATIONS) and their labels.
_VARIANT_LABELS = {'J-noRGB': 'J w/o RGB', 'J-noProp': 'J w/o Prop',
                   'J-noRGB-noProp': 'J w/o RGB + Prop', 'paper-arch': "J, paper's architecture"}
VARIANTS = {name: f'{_VARIANT_LABELS.get(name, name)} (2k)' for name in ABLATIONS}


def variant_file(directory: Path, name: str) -> Path | None:
    """The checkpoint of variant name in directory: forest_<recipe>_j.pt as `forest pipeline
    --recipe ablations` writes it (forest_<name>.pt, the name of earlier runs, too); None
    when there is neither."""
    for path in (directory / f'forest_{ABLATION_RECIPES[name]}_j.pt',
                 directory / f'forest_{name}.pt'):
        if path.is_file():
            return path
    return None


#: the shipped checkpoint's name in the tables.
SHIPPED = 'J-shipped'
LABELS = {'copy_paste': 'CP', 'cp_gravity': 'CP+G', 'DI+SI': 'DI / SI (2k)',
          SHIPPED: 'J shipped (8k)', **VARIANTS}

#: paper numbers beyond report.PAPER (forest_paper.tex): Table 1's DI / SI column, the
#: ablation table (FOREST-DI, direct inserts only) and Table 4's DI + SI columns.
_KEYS = ('n_iou', 'o_iou', 'small', 'medium', 'large', 'surprise', 'non_obvious', 'obvious')
PAPER_EXTRA = {
    'DI+SI': {
        'direct_insert': dict(zip(_KEYS, (0.7017, 0.8550, 0.5771, 0.7263, 0.8021, 0.5623,
                                          0.7354, 0.7920))),
        'sweep_insert': dict(zip(_KEYS, (0.6166, 0.6878, 0.4791, 0.6276, 0.7434, 0.5855,
                                         0.6483, 0.6394))),
    },
    'ablation': {  # FOREST-DI, w/o RGB, w/o Prop, w/o both; direct inserts
        'J': dict(zip(_KEYS, (0.7017, 0.8550, 0.5771, 0.7263, 0.8021, 0.5623, 0.7354,
                              0.7920))),
        'J-noRGB': dict(zip(_KEYS, (0.5799, 0.8232, 0.4549, 0.6093, 0.6756, 0.4238, 0.6186,
                                    0.6745))),
        'J-noProp': dict(zip(_KEYS, (0.6619, 0.8321, 0.5215, 0.6881, 0.7764, 0.5042, 0.7004,
                                     0.7619))),
        'J-noRGB-noProp': dict(zip(_KEYS, (0.5089, 0.7675, 0.3799, 0.5311, 0.6158, 0.3448,
                                           0.5468, 0.6257))),
    },
    # step: (DI+SI rollout, DI+SI teacher forcing); J's columns are in report.PAPER.
    'multistow_disi': {1: (0.6934, 0.6911), 2: (0.6069, 0.6478), 3: (0.4755, 0.5590),
                       4: (0.4458, 0.5773)},
}



# --------------------------------------------------------------------------- computing

def _route_by_mode(direct: Predictor, sweep: Predictor) -> Predictor:
    """DI + SI: direct inserts to one predictor, sweep inserts to the other."""
    def predict(reqs):
        out: list = [None] * len(reqs)
        for mode, pred in ((0, direct), (1, sweep)):
            idx = [i for i, r in enumerate(reqs) if r[2].mode == mode]
            if idx:
                for i, p in zip(idx, pred([reqs[i] for i in idx])):
                    out[i] = p
        return out
    return predict


def model_predictors(models: Mapping[str, WorldModel], protocols: Sequence[str],
                     seed: int = 0) -> dict[str, Predictor]:
    """'name@protocol' -> predictor for every model (DI and SI as one 'DI+SI')."""
    out = {}
    for protocol in protocols:
        def sampling(model, protocol=protocol):
            chosen = PAPER_SAMPLING if protocol == 'paper' else model.sampling
            return chosen.with_(seed=seed)
        for name, model in models.items():
            if name not in ('DI', 'SI'):
                out[f'{name}@{protocol}'] = forest_predictor(model, sampling(model))
        if 'DI' in models and 'SI' in models:
            out[f'DI+SI@{protocol}'] = _route_by_mode(
                forest_predictor(models['DI'], sampling(models['DI'])),
                forest_predictor(models['SI'], sampling(models['SI'])))
    return out


@dataclass
class Rollouts:
    """Per chain, per step N-IoU of one predictor in one mode, and the first chains' frames."""

    scores: list[list[float]]
    #: chain index -> [(pre RGB fed, predicted post slots)] per step.
    frames: dict[int, list[tuple[np.ndarray, np.ndarray]]]


def _rollouts(chains, predict, mode, teacher, keep: Sequence[int]) -> Rollouts:
    frames: dict[int, list] = {i: [] for i in keep}
    trace = [] if keep else None
    scores = rollout_chains(chains, predict, mode, teacher, trace=trace)
    for i, _t, rgb, pred in trace or ():
        if i in frames:
            frames[i].append((rgb, pred))
    return Rollouts(scores, frames)


def compute(samples: Sequence[Sample], models: Mapping[str, WorldModel], *,
            protocols: Sequence[str] = ('paper', 'product'), seed: int = 0,
            dlo: DloPredictor | None = None, multistow: bool = True, resamples: int = 2000,
            progress: bool = True) -> dict:
    """Score baselines and every model at every protocol on the same samples; the tables'
    figures and the claims as a JSON-ready dict (plus '_scored' and '_rollouts' for plots).

    :param models: name -> model; SHIPPED and the VARIANTS names are recognised.
    """
    predictors = {**baseline_predictors(), **model_predictors(models, protocols, seed)}
    scored = score_events(samples, predictors, progress=progress)
    if not scored.samples:
        raise InvalidInputError('paper-tables: no usable samples')
    methods = list(predictors)
    out: dict = {'protocols': list(protocols), 'models': sorted(models),
                 'methods': methods, 'events': len(scored.samples),
                 'direct_insert': sum(s.mode == 0 for s in scored.samples),
                 'sweep_insert': sum(s.mode == 1 for s in scored.samples),
                 'post_iou': scored.table()}
    out['exact_cp_gravity'] = {
        m: {name: int(sum(1 for i, s in enumerate(scored.samples) if s.mode == k and
                          scored.scores[m]['n_iou'][i] == scored.scores['cp_gravity']['n_iou'][i]))
            for k, name in enumerate(MODE_NAMES)}
        for m in methods if '@' in m}
    swapped = [m for m in methods if m != 'copy_paste']
    out['dlo'] = dlo_table(dlo, scored, swapped, progress=progress) if dlo is not None else None
    rolls: dict[str, dict[str, Rollouts]] = {}
    if multistow:
        chains = build_chains(scored.samples, min_length=2)
        keep = sorted(range(len(chains)), key=lambda i: -len(chains[i]))[:2]
        jobs = [('cp_gravity', 'rollout')]
        for p in protocols:
            jobs += [(f'DI+SI@{p}', 'rollout'), (f'J@{p}', 'rollout'),
                     (f'J@{p}', 'rollout_real_rgb'), (f'{SHIPPED}@{p}', 'rollout'),
                     (f'{SHIPPED}@{p}', 'rollout_real_rgb')]
        jobs = [(m, mode) for m, mode in jobs if m in predictors]
        for m, mode in tqdm(jobs, desc='multi-stow', unit='run', disable=not progress):
            rolls.setdefault(m, {})[mode] = _rollouts(chains, predictors[m], mode,
                                                      scored.preds.get(m), keep)
        for m in dict.fromkeys(m for m, _ in jobs):  # teacher forcing: the one-step ones
            rolls[m]['teacher'] = _rollouts(chains, predictors[m], 'teacher', scored.preds[m],
                                            ())
        out['multistow'] = _multistow_table(chains, rolls)
        out['_chains'] = {i: chains[i] for i in keep}
    else:
        out['multistow'] = None
        chains = []
    out['claims'] = {p: claims(out, scored, chains, rolls, p, resamples)
                     for p in protocols}
    out['_scored'] = scored
    out['_rollouts'] = rolls
    return out


def _multistow_table(chains, rolls: Mapping[str, Mapping[str, Rollouts]]) -> list[dict]:
    rows = []
    for t in range(max((len(c) for c in chains), default=0)):
        row: dict = {'step': t + 1, 'count': sum(1 for c in chains if len(c) > t)}
        for m, modes in rolls.items():
            row[m] = {mode: float(np.mean([s[t] for s in r.scores if len(s) > t]))
                      for mode, r in modes.items()}
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- claims

@dataclass(frozen=True)
class Claim:
    """One of the paper's claims as a paired difference a - b that should be > 0 (greater)
    or > -tolerance (not_worse)."""

    table: str
    text: str
    paper: str
    a: str
    b: str
    mode: str
    kind: str = 'greater'
    tolerance: float = 0.0


def _claim_list(protocol: str) -> list[Claim]:
    j, s, disi = f'J@{protocol}', f'{SHIPPED}@{protocol}', f'DI+SI@{protocol}'
    d, w = 'direct_insert', 'sweep_insert'
    ab = {k: f'{k}@{protocol}' for k in ('J-noRGB', 'J-noProp', 'J-noRGB-noProp')}
    return [
        Claim('table1', 'FOREST-J beats CP+G on N-IoU, direct inserts', '+0.339', s,
              'cp_gravity', d),
        Claim('table1', 'FOREST-J beats CP+G on N-IoU, sweep inserts', '+0.426', s,
              'cp_gravity', w),
        Claim('table1', 'FOREST-J raises surprise-stow N-IoU over CP+G', '+0.45 / +0.53', s,
              'cp_gravity', d + ':surprise'),
        Claim('table1', "FOREST-J keeps CP's O-IoU on direct inserts (within 0.01)", '-0.003',
              s, 'copy_paste', d + ':o_iou', 'not_worse', 0.01),
        Claim('table1', "FOREST-J beats CP's O-IoU on sweep inserts", '+0.162', s,
              'copy_paste', w + ':o_iou'),
        Claim('table1', 'joint training is no worse than DI on direct inserts (within 0.02)',
              '+0.000', j, disi, d, 'not_worse', 0.02),
        Claim('table1', 'joint training beats SI on sweep inserts', '+0.026', j, disi, w),
        Claim('ablation', 'without RGB, direct-insert N-IoU drops', '+0.122', j, ab['J-noRGB'],
              d),
        Claim('ablation', 'without the property token, direct-insert N-IoU drops', '+0.040',
              j, ab['J-noProp'], d),
        Claim('ablation', 'without both, it drops further than without RGB', '+0.071',
              ab['J-noRGB'], ab['J-noRGB-noProp'], d),
        Claim('ablation', "(ours, not the paper's) without RGB, sweep-insert N-IoU drops", '-',
              j, ab['J-noRGB'], w),
        Claim('ablation', "(ours, not the paper's) without the property token, sweep-insert "
              'N-IoU drops', '-', j, ab['J-noProp'], w),
        Claim('dlo', "FOREST's masks give a lower DLO MAE than CP+G's, direct inserts",
              '+0.0041', s, 'cp_gravity', d + ':dlo'),
        Claim('dlo', "FOREST's masks give a lower DLO MAE than CP+G's, sweep inserts",
              '+0.0073', s, 'cp_gravity', w + ':dlo'),
        Claim('multistow', 'FOREST-J rollouts beat CP+G rollouts (steps >= 2)',
              '+0.39 / +0.30 / +0.25', s, 'cp_gravity', 'rollout'),
        Claim('multistow', 'errors accumulate: teacher forcing beats rollout (steps >= 2)',
              '+0.04 / +0.08 / +0.16', s, s, 'teacher-rollout'),
        Claim('multistow', 'synthesized RGB costs nothing: rollout with it is within 0.03 of '
              'rollout with real RGB (steps >= 2)', 'almost identical', s, s,
              'rollout-real', 'not_worse', 0.03),
        Claim('architecture', "(ours, not the paper's) the cpu architecture beats the "
              "paper's at equal budget, direct inserts", '-', j, f'paper-arch@{protocol}', d),
        Claim('architecture', "(ours, not the paper's) the same, sweep inserts", '-', j,
              f'paper-arch@{protocol}', w),
    ]


def _stow_values(out, scored: Scored, method: str, what: str) -> tuple[np.ndarray, list]:
    """Per-stow values and bin ids for 'mode', 'mode:o_iou', 'mode:<bucket>', 'mode:dlo'."""
    mode_name, _, metric = what.partition(':')
    mode = MODE_NAMES.index(mode_name)
    idx = [i for i, s in enumerate(scored.samples) if s.mode == mode]
    bins = [scored.samples[i].bin_id for i in idx]
    if metric == 'dlo':
        entry = (out['dlo'] or {}).get(mode_name)
        if entry is None or method not in entry['points']:
            return np.array([]), []
        truth = np.asarray(entry['points']['truth'])
        finite = [i for i in idx if np.isfinite(scored.samples[i].dlo_m)]
        return (-np.abs(np.asarray(entry['points'][method]) - truth),
                [scored.samples[i].bin_id for i in finite])
    if metric == 'o_iou':
        return np.asarray([scored.scores[method]['o_iou'][i] for i in idx]), bins
    values = np.asarray([scored.scores[method]['n_iou'][i] for i in idx])
    if metric in DIFFICULTY_BUCKETS:
        keep = [k for k, i in enumerate(idx)
                if difficulty_bucket(scored.scores['copy_paste']['n_iou'][i]) == metric]
        return values[keep], [bins[k] for k in keep]
    return values, bins


def _chain_values(rolls, chains, a, b, what) -> tuple[np.ndarray, np.ndarray, list]:
    """Per-stow values of steps >= 2 of two rollout series, grouped by chain."""
    pick = {'rollout': ('rollout', 'rollout'), 'teacher-rollout': ('teacher', 'rollout'),
            'rollout-real': ('rollout', 'rollout_real_rgb')}[what]
    ra = rolls.get(a, {}).get(pick[0])
    rb = rolls.get(b, {}).get(pick[1])
    if ra is None or rb is None:
        return np.array([]), np.array([]), []
    va, vb, groups = [], [], []
    for c, (sa, sb) in enumerate(zip(ra.scores, rb.scores)):
        va += sa[1:]
        vb += sb[1:]
        groups += [c] * len(sa[1:])
    return np.asarray(va), np.asarray(vb), groups


def claims(out: Mapping, scored: Scored, chains: Sequence[Sequence[Sample]],
           rolls: Mapping[str, Mapping[str, Rollouts]], protocol: str,
           resamples: int) -> list[dict]:
    """Each claim of the paper at one protocol: the difference, its interval, the verdict."""
    rows = []
    for c in _claim_list(protocol):
        if c.table == 'multistow':
            va, vb, groups = _chain_values(rolls, chains, c.a, c.b, c.mode)
        else:
            va, ga = _stow_values(out, scored, c.a, c.mode) if c.a in scored.scores \
                else (np.array([]), [])
            vb, _ = _stow_values(out, scored, c.b, c.mode) if c.b in scored.scores \
                else (np.array([]), [])
            groups = ga
        row = {'table': c.table, 'claim': c.text, 'paper': c.paper, 'a': c.a, 'b': c.b,
               'what': c.mode}
        if va.size == 0 or va.size != vb.size:
            rows.append({**row, 'verdict': 'not measured', 'difference': None})
            continue
        diff = paired_bootstrap(va, vb, groups, resamples=resamples)
        lo, hi = diff['lo'], diff['hi']
        if lo > -c.tolerance:
            verdict = 'reproduced'
        elif hi < (-c.tolerance if c.kind == 'not_worse' else 0.0):
            verdict = 'opposite'
        else:
            verdict = 'not reproduced'
        rows.append({**row, 'difference': diff, 'stows': int(va.size), 'verdict': verdict})
    return rows


