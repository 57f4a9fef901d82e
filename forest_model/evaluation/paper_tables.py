# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest paper-tables`: the paper's tables and appendix figures, ours beside the paper's.

From the shipped FOREST-J and the variants `tools/paper_variants.sh` trains (FOREST-DI,
FOREST-SI, FOREST-J w/o RGB, w/o Prop, w/o both, the paper's architecture, and a FOREST-J
trained alike as their reference), on the same stows and at each protocol (paper: one sample
of 50 steps from pure noise, plain decoding; product: each checkpoint's sampling config):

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

import argparse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import json
from pathlib import Path
import time

import numpy as np
import torch
from tqdm import tqdm

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.dlo import DloPredictor
from forest_model.errors import InvalidInputError
from forest_model.evaluation.cli import finite_json, stage1_samples
from forest_model.evaluation.metrics import (
    DIFFICULTY_BUCKETS,
    DIFFICULTY_THRESHOLDS,
    MODE_NAMES,
    SIZE_BUCKETS,
    difficulty_bucket,
    paired_bootstrap,
)
from forest_model.evaluation.multistow import build_chains, rollout_chains
from forest_model.evaluation.predictors import Predictor, baseline_predictors, forest_predictor
from forest_model.evaluation.report import PAPER, _f, _subplots, colorize_slots, image_row
from forest_model.evaluation.runner import Scored, dlo_table, score_events
from forest_model.stage1.cli import add_induct_arguments
from forest_model.stage1.sample import Sample
from forest_model.world.model import WorldModel
from forest_model.world.sampling import PAPER_SAMPLING

__all__ = ['PAPER_EXTRA', 'VARIANTS', 'add_arguments', 'compute', 'run', 'write']

#: the variants tools/paper_variants.sh writes as DIR/forest_<name>.pt, and their labels.
VARIANTS = {
    'J': 'J (2k)', 'DI': 'DI (2k)', 'SI': 'SI (2k)', 'J-noRGB': 'J w/o RGB (2k)',
    'J-noProp': 'J w/o Prop (2k)', 'J-noRGB-noProp': 'J w/o RGB + Prop (2k)',
    'paper-arch': "J, paper's architecture (2k)",
}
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
_PAPER_ABLATION = {'J': 'FOREST-DI', 'J-noRGB': 'DI w/o RGB', 'J-noProp': 'DI w/o Prop',
                   'J-noRGB-noProp': 'DI w/o RGB + Prop'}
_ROWS = (('n_iou', 'N-IoU'), ('o_iou', 'O-IoU'), *((b, f'N-IoU {b}') for b in SIZE_BUCKETS),
         *((b, f'N-IoU {b.replace("_", "-")}') for b in DIFFICULTY_BUCKETS))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = __doc__.split('\n\n', 1)[0]
    parser.add_argument('--bags', nargs='+', required=True, metavar='BAG',
                        help='test bags (e.g. bags/sample_test bags/sample_chains)')
    parser.add_argument('--out', required=True, metavar='DIR',
                        help='output directory: README.md (tables, claims), metrics.json, PNGs')
    parser.add_argument('--variants', metavar='DIR',
                        help='directory of tools/paper_variants.sh (forest_<name>.pt for '
                             f'{", ".join(VARIANTS)}); missing ones leave their columns empty')
    parser.add_argument('--checkpoint', default=str(default_world_model_path()),
                        help='the shipped FOREST-J (default: the packaged checkpoint)')
    parser.add_argument('--dlo', default=str(default_dlo_path()),
                        help='DLO predictor (default: the shipped one)')
    parser.add_argument('--protocol', choices=('both', 'paper', 'product'), default='both')
    parser.add_argument('--seed', type=int, default=0, help='sampling seed (default 0)')
    parser.add_argument('--cache', metavar='DIR', help='stage-1 cache (default DIR/cache)')
    parser.add_argument('--no-multistow', action='store_true', help='skip the rollouts')
    parser.add_argument('--max-events', type=int, metavar='N',
                        help='score only the first N usable stows (a quick look)')
    parser.add_argument('--resamples', type=int, default=2000,
                        help='bootstrap resamples of the claims (default 2000)')
    parser.add_argument('--threads', type=int, default=0, metavar='N',
                        help="torch CPU threads (default 0: torch's own choice)")
    add_induct_arguments(parser)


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


# --------------------------------------------------------------------------- writing

def _col(method: str) -> str:
    name = method.partition('@')[0]
    return LABELS.get(name, name)


def _post_iou_md(out, columns: Sequence[str], paper_cols: Sequence[Callable]) -> list[str]:
    lines = []
    for mode, entry in out['post_iou'].items():
        cols = [c for c in columns if c in entry['methods']]
        head = [_col(c) for c in cols] + [f'paper {h}' for h, _ in paper_cols]
        lines += [f'**{mode.replace("_", " ")}** ({entry["count"]} stows)', '',
                  '| | ' + ' | '.join(head) + ' |', '|---' * (len(head) + 1) + '|']
        for key, label in _ROWS:
            cells = []
            for c in cols:
                m = entry['methods'][c]
                v = m.get(key) if key in ('n_iou', 'o_iou') else \
                    m['size'].get(key) if key in SIZE_BUCKETS else m['difficulty'].get(key)
                cells.append(_f(v, 3))
            cells += [_f(get(mode).get(key) if get(mode) else None, 3) for _, get in paper_cols]
            lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return lines


def _claims_md(rows: Sequence[Mapping], table: str) -> list[str]:
    lines = []
    for r in rows:
        if r['table'] != table:
            continue
        d = r['difference']
        got = '-' if d is None else f'{d["mean"]:+.3f} [{d["lo"]:+.3f}, {d["hi"]:+.3f}]'
        lines.append(f'- *{r["claim"]}* (paper {r["paper"]}; ours {got}): **{r["verdict"]}**')
    return lines + ['']


def _paper_post(method):
    return lambda mode: PAPER['post_iou'].get(mode, {}).get(method)


def tables_md(out: Mapping, settings: Mapping[str, str], command: str) -> str:
    """The README.md of the output directory."""
    lines = ["# The paper's tables on our simulator", '',
             f'Regenerate: `{command}`', '',
             f'{out["events"]} successful stows ({out["direct_insert"]} direct, '
             f'{out["sweep_insert"]} sweep insert). Variants: '
             '(2k) = trained by tools/paper_variants.sh (recipe cpu-ablation: the cpu recipe '
             "at 2000 world steps, the shipped mask VAE); 'J shipped (8k)' is forest_cpu_j.pt "
             '(recipe cpu, 8000 steps). '
             "Claims: the difference a - b as the claim is worded (positive: the claim's "
             "direction; the paper's in the same convention), paired 95 % bootstrap over bins "
             '(multi-stow: chains); "not reproduced" '
             'means the interval includes no difference (or the tolerance); "opposite" that it '
             'excludes it on the other side.', '']
    for protocol in out['protocols']:
        lines += [f'## {protocol} protocol', '', f'Sampling: {settings.get(protocol, "")}.', '']
        claims_rows = out['claims'][protocol]
        cols = ['copy_paste', 'cp_gravity', f'DI+SI@{protocol}', f'J@{protocol}',
                f'{SHIPPED}@{protocol}']
        lines += [f'### Table 1: post-stow IoU ({protocol} protocol)', '']
        lines += _post_iou_md(out, cols, [('CP', _paper_post('copy_paste')),
                                          ('CP+G', _paper_post('cp_gravity')),
                                          ('DI / SI', PAPER_EXTRA['DI+SI'].get),
                                          ('J', _paper_post('forest'))])
        lines += _claims_md(claims_rows, 'table1')
        ab = ['J', 'J-noRGB', 'J-noProp', 'J-noRGB-noProp']
        lines += [f'### Ablation on conditioning ({protocol} protocol)', '',
                  'The paper ablates FOREST-DI on direct inserts (its columns); we ablate '
                  'FOREST-J and report both modes.', '']
        lines += _post_iou_md(out, [f'{a}@{protocol}' for a in ab],
                              [(_PAPER_ABLATION[a],
                                (lambda mode, a=a: PAPER_EXTRA['ablation'][a]
                                 if mode == 'direct_insert' else None)) for a in ab])
        lines += _claims_md(claims_rows, 'ablation')
        lines += _arch_md(out, protocol)
        lines += _claims_md(claims_rows, 'architecture')
        lines += _dlo_md(out, protocol)
        lines += _claims_md(claims_rows, 'dlo')
        lines += _multistow_md(out, protocol)
        lines += _claims_md(claims_rows, 'multistow')
    lines += ['## Appendix figures', '',
              '- `cp_niou_hist.png`: copy-paste N-IoU per mode (the difficulty buckets)',
              '- `item_size_hist.png`: new-item size per mode (the size buckets)',
              *(f'- `multistep_{p}.png`: the two longest chains rolled out by the shipped '
                f'FOREST-J at the {p} protocol' for p in out['protocols']), '']
    return '\n'.join(lines)


def _arch_md(out, protocol) -> list[str]:
    lines = [f"### Architecture: the paper's as written vs ours ({protocol} protocol)", '',
             "The paper's: no slot prior, no intent map, no residual prior, epsilon "
             'prediction. Ours (cpu): all four, v prediction. "= CP+G" counts stows whose '
             "N-IoU equals copy-paste+gravity's exactly.", '',
             '| mode | model | N-IoU | O-IoU | = CP+G |', '|---|---|---|---|---|']
    for mode, entry in out['post_iou'].items():
        for name in ('cp_gravity', 'paper-arch', 'J', SHIPPED):
            m = name if name == 'cp_gravity' else f'{name}@{protocol}'
            if m not in entry['methods']:
                continue
            same = out['exact_cp_gravity'].get(m, {}).get(mode)
            lines.append(f'| {mode.replace("_", " ")} | {_col(m)} | '
                         f'{_f(entry["methods"][m]["n_iou"], 3)} | '
                         f'{_f(entry["methods"][m]["o_iou"], 3)} | '
                         f'{"-" if same is None else same} |')
    return lines + ['']


def _dlo_md(out, protocol) -> list[str]:
    if not out['dlo']:
        return []
    cols = ['cp_gravity', f'DI+SI@{protocol}', f'J@{protocol}', f'{SHIPPED}@{protocol}']
    lines = [f'### Table 2 and Figure 4: DLO ({protocol} protocol)', '',
             "MAE of the DLO predicted from each method's post masks against the true DLO "
             '(m); "- GT" its increase over the MAE with ground-truth masks; the cut of that '
             "increase against CP+G's; slope, intercept and R^2 of the DLO predicted from the "
             "method's masks regressed on the DLO predicted from ground-truth masks.", '',
             '| mode | masks | MAE | - GT | cut vs CP+G | slope | intercept | R^2 | paper MAE '
             '| paper - GT |', '|---' * 10 + '|']
    paper_key = {'cp_gravity': 'cp_gravity', f'{SHIPPED}@{protocol}': 'forest'}
    for mode, entry in out['dlo'].items():
        pm = PAPER['dlo'].get(mode, {}).get('mae', {})
        lines.append(f'| {mode.replace("_", " ")} | GT | {_f(entry["mae"]["gt"])} | - | - | - '
                     f'| - | - | {_f(pm.get("gt"))} | - |')
        base = entry['increase_over_gt'].get('cp_gravity')
        for c in [c for c in cols if c in entry['mae']]:
            inc = entry['increase_over_gt'][c]
            cut = None if c == 'cp_gravity' or base is None or base < 1e-4 else 1 - inc / base
            fit = entry['fit'][c]
            p = pm.get(paper_key.get(c, ''))
            lines.append(
                f'| {mode.replace("_", " ")} | {_col(c)} | {_f(entry["mae"][c])} | {_f(inc)} | '
                f'{"-" if cut is None else f"{cut:.0%}"} | {_f(fit["slope"], 3)} | '
                f'{_f(fit["intercept"], 4)} | {_f(fit["r2"], 3)} | {_f(p)} | '
                f'{_f(None if p is None else p - pm["gt"])} |')
    lines.append('')
    lines.append('Paper: the increase over GT cut by 72 % (direct) and 74 % (sweep) against CP+G.')
    return lines + ['']


def _multistow_md(out, protocol) -> list[str]:
    rows = out.get('multistow')
    if not rows:
        return []
    series = [('cp_gravity', 'rollout'), (f'DI+SI@{protocol}', 'rollout'),
              (f'DI+SI@{protocol}', 'teacher'), (f'J@{protocol}', 'rollout'),
              (f'J@{protocol}', 'teacher'), (f'{SHIPPED}@{protocol}', 'rollout'),
              (f'{SHIPPED}@{protocol}', 'teacher'), (f'{SHIPPED}@{protocol}', 'rollout_real_rgb')]
    series = [(m, k) for m, k in series if m in rows[0] and k in rows[0][m]]
    names = {'rollout': 'rollout', 'teacher': 'teacher forcing',
             'rollout_real_rgb': 'rollout, real RGB'}
    head = [f'{_col(m)} {names[k]}' for m, k in series]
    lines = [f'### Multi-stow chains ({protocol} protocol)', '',
             'N-IoU per step. Paper (ARMBench) in the last columns: CP+G, DI + SI rollout, '
             'DI + SI teacher forcing, J rollout, J teacher forcing.', '',
             '| step | chains | ' + ' | '.join(head) + ' | paper CP+G | paper DI+SI rollout | '
             'paper DI+SI teacher | paper J rollout | paper J teacher |',
             '|---' * (len(head) + 7) + '|']
    paper = {r[0]: r for r in PAPER['multistow']}
    for r in rows:
        cells = [_f(r[m][k], 3) for m, k in series]
        p = paper.get(r['step'])
        q = PAPER_EXTRA['multistow_disi'].get(r['step'])
        extra = [_f(p[2], 3) if p else '-', _f(q[0], 3) if q else '-',
                 _f(q[1], 3) if q else '-', _f(p[3], 3) if p else '-',
                 _f(p[4], 3) if p else '-']
        lines.append(f'| {r["step"]} | {r["count"]} | ' + ' | '.join(cells + extra) + ' |')
    return lines + ['']


def plot_histograms(scored: Scored, out_dir: Path) -> list[str]:
    """The appendix's copy-paste N-IoU and item-size histograms per mode."""
    written = []
    for name, values_of, xlabel, lines_at in (
            ('cp_niou_hist.png', lambda idx: [scored.scores['copy_paste']['n_iou'][i]
                                              for i in idx],
             'copy-paste N-IoU', lambda v: DIFFICULTY_THRESHOLDS),
            ('item_size_hist.png', lambda idx: [scored.sizes[i] for i in idx],
             'new-item area / bin area',
             lambda v: tuple(np.quantile(v, [1 / 3, 2 / 3])) if len(v) else ())):
        fig, axes = _subplots(1, 2, figsize=(9, 3.2), squeeze=False)
        for k, mode in enumerate(MODE_NAMES):
            idx = [i for i, s in enumerate(scored.samples) if s.mode == k]
            v = values_of(idx)
            ax = axes[0][k]
            ax.hist(v, bins=20, color='tab:blue' if k == 0 else 'tab:orange')
            for x in lines_at(v):
                ax.axvline(x, color='k', ls='--', lw=1)
            ax.set_title(f'{mode.replace("_", " ")} ({len(v)} stows)', fontsize=9)
            ax.set_xlabel(xlabel)
        axes[0][0].set_ylabel('stows')
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=110)
        written.append(str(out_dir / name))
    return written


def plot_multistep(chains: Mapping[int, Sequence[Sample]], rolls: Rollouts | None,
                   cpg: Rollouts | None, path: Path) -> bool:
    """The appendix's multi-step figure: a row per stow of each chain: real pre RGB, the
    synthesized pre RGB the rollout fed, ground-truth post masks, FOREST's rolled-out
    prediction (and CP+G's)."""
    if rolls is None:
        return False
    rows = [(c, t) for c in chains if c in rolls.frames for t in range(len(rolls.frames[c]))]
    if not rows:
        return False
    cols = ['real pre RGB', 'synthesized pre RGB', 'ground truth', 'FOREST rollout',
            'CP+G rollout']
    fig, axes = _subplots(len(rows), len(cols), figsize=(2.0 * len(cols), 2.0 * len(rows)),
                          squeeze=False)
    for r, (c, t) in enumerate(rows):
        s = chains[c][t]
        rgb, pred = rolls.frames[c][t]
        images = [s.pre_rgb, rgb, colorize_slots(s.post_slots), colorize_slots(pred),
                  colorize_slots(cpg.frames[c][t][1]) if cpg and c in cpg.frames
                  else np.zeros_like(s.pre_rgb)]
        image_row(axes[r], images, cols if r == 0 else None, fontsize=8)
        score = rolls.scores[c][t]
        axes[r][0].set_ylabel(f'{s.bin_id} step {t + 1}\n'
                              f'{"direct" if s.mode == 0 else "sweep"}, N-IoU {score:.2f}',
                              fontsize=7)
    fig.suptitle('Multi-stow rollouts: red = new item', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return True


def write(out_dir: str | Path, out: dict, settings: Mapping[str, str], command: str) -> list[str]:
    """README.md, metrics.json and the figures into out_dir; returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scored = out['_scored']
    files = plot_histograms(scored, out_dir)
    rolls = out.get('_rollouts') or {}
    for p in out['protocols']:
        m = f'{SHIPPED}@{p}'
        path = out_dir / f'multistep_{p}.png'
        if m in rolls and plot_multistep(out.get('_chains', {}), rolls[m].get('rollout'),
                                         rolls.get('cp_gravity', {}).get('rollout'), path):
            files.append(str(path))
    public = {k: v for k, v in out.items() if not k.startswith('_')}
    if public.get('dlo'):
        public['dlo'] = {mode: {k: v for k, v in e.items() if k != 'points'}
                         for mode, e in public['dlo'].items()}
    (out_dir / 'metrics.json').write_text(json.dumps(finite_json(
        {**public, 'settings': dict(settings), 'command': command}), indent=1))
    (out_dir / 'README.md').write_text(tables_md(out, settings, command))
    return [str(out_dir / 'README.md'), str(out_dir / 'metrics.json'), *files]


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    if args.threads:
        torch.set_num_threads(args.threads)
    models = {SHIPPED: WorldModel.load(args.checkpoint)}
    missing = []
    if args.variants:
        for name in VARIANTS:
            path = Path(args.variants) / f'forest_{name}.pt'
            if path.is_file():
                models[name] = WorldModel.load(path)
            else:
                missing.append(name)
    if missing:
        print(f'paper-tables: no checkpoint for {", ".join(missing)} in {args.variants} '
              '(tools/paper_variants.sh trains them); their columns stay empty')
    resolutions = {m.resolution for m in models.values()}
    if len(resolutions) != 1:
        raise InvalidInputError(f'paper-tables: the checkpoints differ in resolution '
                                f'{sorted(resolutions)}')
    out_dir = Path(args.out)
    cache = Path(args.cache) if args.cache else out_dir / 'cache'
    _, samples, _, _ = stage1_samples(args, cache, resolutions.pop(),
                                      min(m.max_slots for m in models.values()))
    protocols = ('paper', 'product') if args.protocol == 'both' else (args.protocol,)
    dlo = DloPredictor.load(args.dlo) if args.dlo else None
    out = compute(samples, models, protocols=protocols, seed=args.seed, dlo=dlo,
                  multistow=not args.no_multistow, resamples=args.resamples)
    settings = {p: (PAPER_SAMPLING if p == 'paper' else models[SHIPPED].sampling)
                .with_(seed=args.seed).describe() + ('' if p == 'paper' else
                                                     " (each variant: its checkpoint's)")
                for p in protocols}
    command = 'forest paper-tables ' + ' '.join(
        [f'--bags {" ".join(str(b) for b in args.bags)}', f'--out {args.out}'] +
        ([f'--variants {args.variants}'] if args.variants else []) +
        ([f'--protocol {args.protocol}'] if args.protocol != 'both' else []))
    files = write(out_dir, out, settings, command)
    for p in protocols:
        for r in out['claims'][p]:
            print(f'[{p}] {r["verdict"]:>15}: {r["claim"]}')
    print(f'wrote {len(files)} files into {out_dir} ({time.perf_counter() - t0:.0f} s)')
    return 0
