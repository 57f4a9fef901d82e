# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A learned value of each candidate of a pod decision, trained on executed branches.

FOREST predicts one plausible outcome per candidate; a planner needs their order. The value
head reads, per candidate, what FOREST predicted (its capacity, geometric and learned DLO,
its confidence), the intent, and what the cameras show of the bin and the item
(``candidate_features``), and returns the candidate's value in meters of capacity LO. It is
trained on states where every candidate was executed in the simulator (the pod protocol's
oracle values: ``forest plan-eval --pod --judge on --save-ranking``), with a listwise loss
per state (softmax cross-entropy against the realized values' softmax) beside a regression
term, so that its output keeps the scale of meters (``train_value_head``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import os

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from forest_model.errors import CheckpointError, InvalidInputError
from forest_model.geometry import capacity_from_gaps, gaps_from_masks, lo_from_gaps
from forest_model.settings import setting
from forest_model.types import StowIntent, StowMode

__all__ = ['FEATURES', 'FORMAT_VALUE', 'PodValueHead', 'ValueTraining', 'candidate_features',
           'train_value_head']

FORMAT_VALUE = 'forest-pod-value-v1'
#: One row per candidate, in this order.
FEATURES = ('sweep', 'box_x0', 'box_x1', 'box_width', 'sweep_x0', 'sweep_x1', 'sweep_width',
            'capacity_dlo_m', 'geometric_dlo_m', 'learned_dlo_m', 'confidence',
            'packed_capacity_dlo_m', 'bin_width_m', 'free_fraction', 'capacity_before_m',
            'lo_before_m', 'gaps', 'widest_gap_m', 'item_width_m', 'item_height_fraction',
            'items_in_bin', 'pred_gaps', 'pred_widest_gap_m', 'pred_free_m',
            'pred_new_width_m', 'pred_top_fraction')


def _predicted(post: np.ndarray, bin_width_m: float) -> list[float]:
    """What a predicted label image (0 background, 1 the new item) shows: its free gaps, the
    widest, the free width, the new item's width (m) and its top (fraction of the height)."""
    gaps = gaps_from_masks(post, bin_width_m)
    new = np.asarray(post) == 1
    cols = np.nonzero(new.any(axis=0))[0]
    rows = np.nonzero((np.asarray(post) != 0).any(axis=1))[0]
    h, w = post.shape
    return [float(len(gaps)), max((b - a for a, b in gaps), default=0.0),
            sum(b - a for a, b in gaps),
            (cols.max() - cols.min() + 1) / w * bin_width_m if cols.size else 0.0,
            1.0 - rows.min() / h if rows.size else 0.0]


def candidate_features(pre_labels: np.ndarray, item: np.ndarray, bin_width_m: float,
                       intents: Sequence[StowIntent], capacity_dlo_m: Sequence[float],
                       geometric_dlo_m: Sequence[float], learned_dlo_m: Sequence[float],
                       confidence: Sequence[float], item_widths_m: tuple[float, float],
                       post_labels: Sequence[np.ndarray]) -> np.ndarray:
    """(K, len(FEATURES)) float32 rows for one bin's K candidates.

    :param pre_labels: (H, W) pre-stow label image spanning the opening wall to wall.
    :param item: (R, R) bool canonical item on the planner's grid (R columns = the bin width).
    :param post_labels: per candidate FOREST's predicted label image (1 = the new item).
    """
    k = len(intents)
    if not (len(capacity_dlo_m) == len(geometric_dlo_m) == len(learned_dlo_m)
            == len(confidence) == len(post_labels) == k):
        raise InvalidInputError('candidate_features: one value of each kind per candidate')
    gaps = gaps_from_masks(pre_labels, bin_width_m)
    gaps_norm = [(a / bin_width_m, b / bin_width_m) for a, b in gaps]
    cols = np.nonzero(np.asarray(item).any(axis=0))[0]
    rows = np.nonzero(np.asarray(item).any(axis=1))[0]
    r = item.shape[0]
    item_w = (cols.max() - cols.min() + 1) / r * bin_width_m if cols.size else 0.0
    item_h = (rows.max() - rows.min() + 1) / r if rows.size else 0.0
    free = sum(b - a for a, b in gaps)
    per_bin = [bin_width_m, free / bin_width_m, capacity_from_gaps(gaps, item_widths_m),
               lo_from_gaps(gaps), float(len(gaps)),
               max((b - a for a, b in gaps), default=0.0), item_w, item_h,
               float(len(np.unique(pre_labels)) - (1 if (pre_labels == 0).any() else 0))]
    out = np.zeros((k, len(FEATURES)), np.float32)
    for j, intent in enumerate(intents):
        x0, _, x1, _ = intent.placement_box
        sweep = intent.mode == StowMode.SWEEP_INSERT and intent.sweep_box is not None
        s0, _, s1, _ = intent.sweep_box if sweep else (0.0, 0.0, 0.0, 0.0)
        packed = 0.0
        if not sweep:
            mid = 0.5 * (x0 + x1)
            for (a, b), (an, bn) in zip(gaps, gaps_norm):
                if an - 1e-6 <= mid <= bn + 1e-6:
                    packed = (capacity_from_gaps([(0.0, max(0.0, b - a - item_w))],
                                                 item_widths_m)
                              - capacity_from_gaps([(0.0, b - a)], item_widths_m))
                    break
        out[j] = [float(sweep), x0, x1, x1 - x0, s0, s1, s1 - s0, capacity_dlo_m[j],
                  geometric_dlo_m[j], learned_dlo_m[j], confidence[j], packed, *per_bin,
                  *_predicted(post_labels[j], bin_width_m)]
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


class PodValueHead(nn.Module):
    """Standardized features -> a candidate's value (m of capacity LO)."""

    def __init__(self, mean: torch.Tensor, std: torch.Tensor, hidden: int = 64) -> None:
        super().__init__()
        self.register_buffer('mean', mean.float())
        self.register_buffer('std', std.float())
        n = mean.numel()
        self.net = nn.Sequential(nn.Linear(n, hidden), nn.SiLU(), nn.Linear(hidden, hidden),
                                 nn.SiLU(), nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x - self.mean) / self.std).squeeze(-1)

    @torch.no_grad()
    def value(self, features: np.ndarray) -> np.ndarray:
        """(K, F) features -> (K,) values in meters."""
        x = torch.from_numpy(np.asarray(features, np.float32))
        if x.ndim != 2 or x.shape[1] != self.mean.numel():
            raise InvalidInputError(f'value head: expected (K, {self.mean.numel()}) features, '
                                    f'got {tuple(x.shape)}')
        return self.eval()(x).numpy().astype(np.float64)

    def save(self, path: str | os.PathLike, meta: dict) -> None:
        torch.save({'format': FORMAT_VALUE, 'features': list(FEATURES),
                    'hidden': self.net[0].out_features, 'state_dict': self.state_dict(),
                    'meta': meta}, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> PodValueHead:
        try:
            data = torch.load(path, map_location='cpu', weights_only=True)
        except (OSError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f'{path}: cannot load a value head: {exc}') from exc
        if not isinstance(data, dict) or data.get('format') != FORMAT_VALUE:
            raise CheckpointError(f'{path}: not a {FORMAT_VALUE} checkpoint')
        if list(data['features']) != list(FEATURES):
            raise CheckpointError(f'{path}: trained on other features: {data["features"]}')
        state = data['state_dict']
        head = cls(state['mean'], state['std'], int(data['hidden']))
        head.load_state_dict(state)
        head.meta = dict(data.get('meta', {}))
        return head.eval()


@dataclass(frozen=True)
class ValueTraining:
    """How the value head is fitted (its recipe)."""

    steps: int = setting(3000, 'optimizer steps', low=1, metavar='N')
    lr: float = setting(2e-3, 'peak learning rate (AdamW, cosine decay)', low=0.0,
                        low_open=True, metavar='LR')
    weight_decay: float = setting(1e-4, 'AdamW weight decay', low=0.0, metavar='W')
    temperature_m: float = setting(0.01, 'softmax temperature of the listwise loss (m)',
                                   low=0.0, low_open=True, metavar='M')
    regression: float = setting(1.0, 'weight of the squared error beside the listwise loss',
                                low=0.0, metavar='W')
    states_per_batch: int = setting(64, 'states per optimizer step', low=1, metavar='N')
    seed: int = setting(0, 'seed of the initialization and the batches', low=0, metavar='S')


def train_value_head(x: np.ndarray, y: np.ndarray, group: np.ndarray,
                     cfg: ValueTraining = ValueTraining(), progress: bool = True
                     ) -> PodValueHead:
    """Fit the head on rows x (N, F) with realized values y (N,) (m), grouped by state
    (group (N,) ints: rows of one state compete in the listwise loss)."""
    x, y, group = (np.asarray(a) for a in (x, y, group))
    if x.ndim != 2 or x.shape[1] != len(FEATURES) or len(y) != len(x) or len(group) != len(x):
        raise InvalidInputError(f'train_value_head: x {x.shape}, y {y.shape}, group '
                                f'{group.shape}')
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    xt = torch.from_numpy(x.astype(np.float32))
    head = PodValueHead(xt.mean(0), xt.std(0).clamp_min(1e-6))
    states = [np.nonzero(group == g)[0] for g in np.unique(group)]
    states = [s for s in states if len(s) >= 2]
    if not states:
        raise InvalidInputError('train_value_head: no state with two or more candidates')
    # states padded to (S, K max, F) with a mask: one forward pass per batch of states
    k_max = max(len(s) for s in states)
    xs = torch.zeros(len(states), k_max, x.shape[1])
    ys = torch.zeros(len(states), k_max)
    mask = torch.zeros(len(states), k_max, dtype=torch.bool)
    for i, rows in enumerate(states):
        xs[i, :len(rows)] = xt[rows]
        ys[i, :len(rows)] = torch.from_numpy(y[rows].astype(np.float32))
        mask[i, :len(rows)] = True
    opt = torch.optim.AdamW(head.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps)
    for _ in tqdm(range(cfg.steps), desc='value head', unit='step', disable=not progress):
        picked = torch.from_numpy(rng.choice(len(states), size=min(cfg.states_per_batch,
                                                                   len(states)),
                                             replace=False))
        xb, yb, mb = xs[picked], ys[picked], mask[picked]
        pred = head(xb)                                                   # (B, K)
        off = torch.finfo(pred.dtype).min
        target = torch.softmax((yb / cfg.temperature_m).masked_fill(~mb, off), -1)
        logp = torch.log_softmax((pred / cfg.temperature_m).masked_fill(~mb, off), -1)
        listwise = -(target * logp.masked_fill(~mb, 0.0)).sum(-1).mean()
        squared = (((pred - yb) ** 2) * mb).sum() / mb.sum()
        loss = listwise + cfg.regression * 1e3 * squared
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    return head.eval()
