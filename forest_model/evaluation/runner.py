# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Score predictors on samples: post-stow IoU per event, the DLO swap test, metrics dicts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import spearmanr
from tqdm import tqdm

from forest_model.dlo import DloPredictor, encode_samples
from forest_model.evaluation.metrics import (
    MODE_NAMES,
    difficulty_bucket,
    linear_fit,
    paired_bootstrap,
    post_iou_table,
    size_buckets,
    size_ratio,
)
from forest_model.evaluation.predictors import Predictor
from forest_model.geometry import n_iou, o_iou
from forest_model.stage1.sample import Sample

__all__ = ['RELIABILITY_GROUPS', 'Scored', 'dlo_table', 'headline', 'per_event_records',
           'reliability', 'score_events']

#: Confidence groups of the reliability table (deciles).
RELIABILITY_GROUPS = 10


@dataclass
class Scored:
    """Single-step predictions and scores of every method on the same samples."""

    samples: list[Sample]
    #: method -> stow_id -> predicted post slots (S, R, R) bool.
    preds: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    #: method -> {'n_iou': [...], 'o_iou': [...]} aligned with samples.
    scores: dict[str, dict[str, list[float]]] = field(default_factory=dict)

    @property
    def modes(self) -> list[int]:
        return [s.mode for s in self.samples]

    @property
    def sizes(self) -> list[float]:
        return [size_ratio(s.post_slots[0]) for s in self.samples]

    def table(self) -> dict:
        """Paper Table 1 (see metrics.post_iou_table)."""
        return post_iou_table(self.modes, self.sizes, self.scores, reference='copy_paste')


def score_events(samples: Sequence[Sample], predictors: Mapping[str, Predictor], *,
                 chunk: int = 16, progress: bool = True) -> Scored:
    """Run every predictor on every sample from its ground-truth pre state, chunk at a time."""
    usable = [s for s in samples if s.post_slots.shape == s.pre_slots.shape]
    scored = Scored(list(usable))
    for name in predictors:
        scored.preds[name] = {}
        scored.scores[name] = {'n_iou': [], 'o_iou': []}
    bar = tqdm(total=len(usable), desc='eval events', unit='ev', disable=not progress)
    for start in range(0, len(usable), chunk):
        part = usable[start:start + chunk]
        for name, predict in predictors.items():
            preds = predict([(s.pre_slots, s.pre_rgb, s) for s in part])
            for s, pred in zip(part, preds):
                scored.preds[name][s.stow_id] = pred
                scored.scores[name]['n_iou'].append(n_iou(pred, s.post_slots))
                scored.scores[name]['o_iou'].append(o_iou(pred, s.post_slots))
        bar.update(len(part))
    bar.close()
    return scored


def per_event_records(scored: Scored) -> list[dict]:
    """One JSON-ready row per event: id, mode, size bucket, difficulty, IoUs per method."""
    rows = []
    size_lab: dict[str, str] = {}
    for mode in (0, 1):
        idx = [i for i, s in enumerate(scored.samples) if s.mode == mode]
        labels, _ = size_buckets([scored.sizes[i] for i in idx])
        size_lab.update({scored.samples[i].stow_id: lab for i, lab in zip(idx, labels)})
    sizes = scored.sizes
    for i, s in enumerate(scored.samples):
        rows.append({
            'stow_id': s.stow_id, 'bin_id': s.bin_id, 'mode': MODE_NAMES[s.mode],
            'chain_step': s.chain_step, 'size': sizes[i], 'size_bucket': size_lab[s.stow_id],
            'difficulty': difficulty_bucket(scored.scores['copy_paste']['n_iou'][i]),
            'n_iou': {m: v['n_iou'][i] for m, v in scored.scores.items()},
            'o_iou': {m: v['o_iou'][i] for m, v in scored.scores.items()},
            'dlo_m': s.dlo_m,
        })
    return rows


def dlo_table(dlo: DloPredictor, scored: Scored, methods: Sequence[str], *,
              progress: bool = True) -> dict:
    """Paper Table 2 and Figure 4: DLO MAE with GT vs swapped post masks, regressions.

    :returns: {mode: {'count', 'mae': {post: m}, 'increase_over_gt': {method: m},
        'fit': {method: LinearFit dict}, 'points': {'truth', 'gt', method...: [...]}}}
    """
    samples = scored.samples
    widths = np.array([s.bin_width_m for s in samples])
    truth = np.array([s.dlo_m for s in samples])
    preds = {'gt': dlo.predict_fraction(encode_samples(samples, dlo.encoder, dlo.cfg,
                                                       progress=progress)) * widths}
    for m in methods:
        posts = [scored.preds[m][s.stow_id] for s in samples]
        preds[m] = dlo.predict_fraction(encode_samples(samples, dlo.encoder, dlo.cfg, posts,
                                                       progress=progress)) * widths
    modes = np.array([s.mode for s in samples])
    out: dict = {}
    for mode, name in enumerate(MODE_NAMES):
        idx = np.flatnonzero((modes == mode) & np.isfinite(truth))
        if idx.size == 0:
            continue
        mae = {k: float(np.mean(np.abs(v[idx] - truth[idx]))) for k, v in preds.items()}
        out[name] = {
            'count': int(idx.size),
            'mae': mae,
            'increase_over_gt': {m: mae[m] - mae['gt'] for m in methods},
            'fit': {m: linear_fit(preds['gt'][idx], preds[m][idx]).as_dict() for m in methods},
            'points': {'truth': truth[idx].tolist(),
                       **{k: v[idx].tolist() for k, v in preds.items()}},
        }
    return out


def headline(scored: Scored, protocols: Mapping[str, Mapping]) -> dict:
    """FOREST against its protocol's baseline per mode, paired over the same stows.

    :param protocols: method -> {'protocol', 'item', 'baseline', ...} (forest eval's).
    :returns: {protocol: {'method', 'baseline', 'item', mode: {'count', 'n_iou',
        'baseline_n_iou', 'o_iou', 'baseline_o_iou', 'difference': paired_bootstrap over
        bins of the N-IoU differences}}}.
    """
    out: dict = {}
    bins = np.array([s.bin_id for s in scored.samples])
    modes = np.array(scored.modes)
    for method, info in protocols.items():
        base = info['baseline']
        entry: dict = {'method': method, 'baseline': base, 'item': info['item']}
        for mode, name in enumerate(MODE_NAMES):
            idx = np.flatnonzero(modes == mode)
            if idx.size == 0:
                continue
            f, b = (np.asarray(scored.scores[m]['n_iou'])[idx] for m in (method, base))
            entry[name] = {
                'count': int(idx.size), 'n_iou': float(f.mean()),
                'baseline_n_iou': float(b.mean()),
                'o_iou': float(np.mean(np.asarray(scored.scores[method]['o_iou'])[idx])),
                'baseline_o_iou': float(np.mean(np.asarray(scored.scores[base]['o_iou'])[idx])),
                'difference': paired_bootstrap(f, b, bins[idx])}
        out[info['protocol']] = entry
    return out


def reliability(scored: Scored, method: str, confidences: Mapping[str, float], *,
                groups: int = RELIABILITY_GROUPS) -> dict:
    """How well a method's confidence ranks its N-IoU, per mode: Spearman's rank correlation
    and the mean N-IoU of each confidence group (deciles by rank, ties split by order).

    :returns: {mode: {'count', 'spearman', 'groups': [{'confidence', 'n_iou', 'count'}]}}.
    """
    out: dict = {}
    modes = np.array(scored.modes)
    conf = np.array([confidences.get(s.stow_id, np.nan) for s in scored.samples])
    niou = np.asarray(scored.scores[method]['n_iou'], dtype=np.float64)
    for mode, name in enumerate(MODE_NAMES):
        idx = np.flatnonzero((modes == mode) & np.isfinite(conf))
        if idx.size < 3:
            continue
        c, n = conf[idx], niou[idx]
        rho = float(spearmanr(c, n).statistic) if np.ptp(c) > 0 else float('nan')
        order = np.argsort(c, kind='stable')
        parts = [p for p in np.array_split(order, min(groups, idx.size)) if p.size]
        out[name] = {'count': int(idx.size), 'spearman': rho,
                     'groups': [{'confidence': float(c[p].mean()), 'n_iou': float(n[p].mean()),
                                 'count': int(p.size)} for p in parts]}
    return out
