# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Post-stow IoU tables, size and difficulty buckets, linear regression (section 4.1, app. D).

The per-mask scores themselves (IoU, N-IoU, O-IoU) are in forest_model.geometry.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from forest_model.errors import InvalidInputError

__all__ = [
    'DIFFICULTY_BUCKETS',
    'DIFFICULTY_THRESHOLDS',
    'LinearFit',
    'MODE_NAMES',
    'SIZE_BUCKETS',
    'difficulty_bucket',
    'linear_fit',
    'paired_bootstrap',
    'post_iou_table',
    'size_buckets',
    'size_ratio',
]

MODE_NAMES = ('direct_insert', 'sweep_insert')
SIZE_BUCKETS = ('small', 'medium', 'large')
DIFFICULTY_BUCKETS = ('surprise', 'non_obvious', 'obvious')
#: Copy-paste N-IoU below the first is a surprise, above the second obvious (appendix D).
DIFFICULTY_THRESHOLDS = (0.05, 0.60)


def size_ratio(new_item_mask: np.ndarray) -> float:
    """Normalized new-item size: mask area / bin area (the R x R grid covers the bin opening)."""
    mask = np.asarray(new_item_mask, dtype=bool)
    return float(np.count_nonzero(mask) / mask.size)


def size_buckets(sizes: Sequence[float]) -> tuple[list[str], tuple[float, float]]:
    """Label sizes small / medium / large by their 1/3 and 2/3 quantiles.

    small: size < q1; large: size > q2; medium otherwise (q1 <= size <= q2). Call once per mode.

    :returns: (labels, (q1, q2)).
    """
    values = np.asarray(sizes, dtype=np.float64)
    if values.size == 0:
        return [], (float('nan'), float('nan'))
    q1, q2 = (float(q) for q in np.quantile(values, [1 / 3, 2 / 3]))
    labels = ['small' if v < q1 else 'large' if v > q2 else 'medium' for v in values]
    return labels, (q1, q2)


def difficulty_bucket(copy_paste_n_iou: float) -> str:
    """Difficulty from the copy-paste N-IoU: < 0.05 surprise, 0.05-0.60 non-obvious, > 0.60."""
    lo, hi = DIFFICULTY_THRESHOLDS
    if copy_paste_n_iou < lo:
        return 'surprise'
    if copy_paste_n_iou > hi:
        return 'obvious'
    return 'non_obvious'


@dataclass(frozen=True)
class LinearFit:
    """Least-squares line y = intercept + slope * x and its R^2 (section 4.1)."""

    slope: float
    intercept: float
    r2: float
    n: int

    def as_dict(self) -> dict[str, float]:
        return {'slope': self.slope, 'intercept': self.intercept, 'r2': self.r2, 'n': self.n}


def linear_fit(x: Sequence[float], y: Sequence[float]) -> LinearFit:
    """Fit y = a + b x by least squares; R^2 = 1 - SS_res / SS_tot of y (NaN if degenerate)."""
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    if xs.shape != ys.shape or xs.ndim != 1:
        raise InvalidInputError(
            f'linear_fit: x and y must be equal 1-D, got {xs.shape}, {ys.shape}')
    nan = float('nan')
    if xs.size < 2 or np.ptp(xs) == 0:
        return LinearFit(nan, nan, nan, int(xs.size))
    slope, intercept = np.polyfit(xs, ys, 1)
    residual = ys - (intercept + slope * xs)
    ss_tot = float(np.sum((ys - ys.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residual ** 2)) / ss_tot if ss_tot > 0 else nan
    return LinearFit(float(slope), float(intercept), r2, int(xs.size))


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float('nan')


def post_iou_table(modes: Sequence[int], sizes: Sequence[float],
                   scores: Mapping[str, Mapping[str, Sequence[float]]],
                   reference: str = 'copy_paste') -> dict:
    """The post-stow IoU table (paper Table 1) from per-event scores.

    :param modes: per event 0 (direct insert) or 1 (sweep insert).
    :param sizes: per event normalized new-item size (``size_ratio``).
    :param scores: method -> {'n_iou': [...], 'o_iou': [...]} per event, aligned with modes.
    :param reference: the method whose N-IoU defines difficulty (copy-paste, appendix D).
    :returns: {mode name: {'count', 'size_quantiles', 'bucket_counts', 'methods':
        {method: {'n_iou', 'o_iou', 'size': {bucket: n_iou}, 'difficulty': {bucket: n_iou}}}}}
    """
    if reference not in scores:
        raise InvalidInputError(f'post_iou_table: reference method {reference!r} not scored')
    modes_arr = np.asarray(modes, dtype=int)
    table: dict = {}
    for mode, name in enumerate(MODE_NAMES):
        idx = np.nonzero(modes_arr == mode)[0]
        if idx.size == 0:
            continue
        size_lab, quant = size_buckets([sizes[i] for i in idx])
        diff_lab = [difficulty_bucket(scores[reference]['n_iou'][i]) for i in idx]
        entry = {
            'count': int(idx.size),
            'size_quantiles': list(quant),
            'bucket_counts': {
                'size': {b: size_lab.count(b) for b in SIZE_BUCKETS},
                'difficulty': {b: diff_lab.count(b) for b in DIFFICULTY_BUCKETS},
            },
            'methods': {},
        }
        for method, per in scores.items():
            n = [per['n_iou'][i] for i in idx]
            o = [per['o_iou'][i] for i in idx]
            entry['methods'][method] = {
                'n_iou': _mean(n),
                'o_iou': _mean(o),
                'size': {b: _mean([v for v, lab in zip(n, size_lab) if lab == b])
                         for b in SIZE_BUCKETS},
                'difficulty': {b: _mean([v for v, lab in zip(n, diff_lab) if lab == b])
                               for b in DIFFICULTY_BUCKETS},
            }
        table[name] = entry
    return table


def paired_bootstrap(a: Sequence[float], b: Sequence[float], groups: Sequence, *,
                     resamples: int = 2000, seed: int = 0) -> dict[str, float]:
    """Mean of a - b over paired values and its 95 % percentile interval, resampling whole
    groups (e.g. the stows of one bin, which are not independent) with replacement.

    :returns: {'mean', 'lo', 'hi', 'groups'}.
    """
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if d.ndim != 1 or d.size != len(groups) or d.size == 0:
        raise InvalidInputError(f'paired_bootstrap: a, b and groups must be equal non-empty '
                                f'1-D, got {np.shape(a)}, {np.shape(b)}, {len(groups)}')
    _, codes = np.unique(np.asarray([str(g) for g in groups]), return_inverse=True)
    sums = np.bincount(codes, weights=d)
    counts = np.bincount(codes).astype(np.float64)
    rng = np.random.default_rng(seed)
    picks = rng.integers(len(sums), size=(int(resamples), len(sums)))
    boot = sums[picks].sum(axis=1) / counts[picks].sum(axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {'mean': float(d.mean()), 'lo': float(lo), 'hi': float(hi),
            'groups': int(len(sums))}
