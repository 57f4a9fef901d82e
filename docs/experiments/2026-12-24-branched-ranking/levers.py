# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The levers of docs/experiments/2026-12-24-branched-ranking.md, on validation seeds only.

    python levers.py heads      # the value head: training data, steps, target (3 seeds each)
    python levers.py curve      # the value head on a quarter, half, all of the 4k pymunk set
    python levers.py rules      # rules on FOREST's predicted masks instead of a learned head
    python levers.py cnn        # a CNN on masks and intents (no FOREST), 1500 steps
    python levers.py outcomes   # how repeatable the branches' outcomes are

Inputs are under data/branched/ (the commands in docs/results/ranking/README.md; the CNN's
arrays come from the bags directly). Every score is the per-state ranking of
forest_model.evaluation.ranking (states whose branches came out alike left out).
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.stats import spearmanr
import torch
from torch import nn

from forest_model.bag import iter_events
from forest_model.evaluation.closed_loop import cpg_posts
from forest_model.evaluation.ranking import branched_states
from forest_model.online import pod_value
from forest_model.online.pod_value import ValueTraining, train_value_head

DATA = 'data/branched/'
TRAIN = {'pymunk 4k': 'pymunk_train', 'pymunk 16k': 'pymunk_train16k',
         'bullet 1.2k': 'bullet_train', 'bullet 2.4k': 'bullet_train2'}
VAL = {'pymunk 6000': 'pymunk_val', 'bullet 7200': 'bullet_val'}


def scores(values: np.ndarray, d: dict) -> tuple[float, float, float]:
    """Mean per-state (Spearman, top-1, regret mm) over all candidates."""
    rho, top1, regret = [], [], []
    for g in np.unique(d['group']):
        rows = d['group'] == g
        v, t = values[rows], d['y'][rows]
        if len(t) < 2 or np.ptp(t) <= 1e-9:
            continue
        pick = int(np.argmax(v))
        rho.append(spearmanr(v, t)[0] if np.ptp(v) > 0 else np.nan)
        top1.append(float(t.max() - t[pick] <= 1e-9))
        regret.append(1000 * (t.max() - t[pick]))
    return (round(float(np.nanmean(rho)), 3), round(float(np.mean(top1)), 3),
            round(float(np.mean(regret)), 1))


def concat(parts: list[dict]) -> dict:
    out: dict[str, list] = {}
    offset = 0
    for d in parts:
        for key in ('x', 'y', 'y_repeat', 'group', 'mode'):
            out.setdefault(key, []).append(d[key] + (offset if key == 'group' else 0))
        offset += int(d['group'].max()) + 1
    return {k: np.concatenate(v) for k, v in out.items()}


def heads() -> None:
    load = {k: dict(np.load(f'{DATA}{v}.npz')) for k, v in {**TRAIN, **VAL}.items()}
    for name in VAL:
        d = load[name]
        print(name, 'FOREST score (geometric DLO + 0.02 x confidence)',
              scores(d['x'][:, 8] + 0.02 * d['x'][:, 10], d), 'oracle', scores(d['y_repeat'], d))
    runs = [('pymunk 4k + bullet 1.2k', ['pymunk 4k', 'bullet 1.2k'], 'realized', (1000, 3000)),
            ('pymunk 4k + bullet 1.2k', ['pymunk 4k', 'bullet 1.2k'], 'mean of two', (1000,)),
            ('pymunk 16k + bullet 1.2k', ['pymunk 16k', 'bullet 1.2k'], 'realized', (1000, 3000)),
            ('pymunk 16k + bullet 3.6k', ['pymunk 16k', 'bullet 1.2k', 'bullet 2.4k'],
             'realized', (1000, 3000))]
    for label, parts, target, steps_list in runs:
        d = concat([load[p] for p in parts])
        y = d['y'] if target == 'realized' else 0.5 * (d['y'] + d['y_repeat'])
        for steps in steps_list:
            got = []
            for seed in (0, 1, 2):
                head = train_value_head(d['x'], y, d['group'], ValueTraining(steps=steps,
                                                                             seed=seed),
                                        progress=False)
                got.append([scores(head.value(load[v]['x']), load[v]) for v in VAL])
            mean = np.mean(np.array(got), axis=0).round(3)
            print(f'{label}, target {target}, {steps} steps:',
                  {v: tuple(m) for v, m in zip(VAL, mean)}, flush=True)


def curve() -> None:
    train = dict(np.load(f'{DATA}pymunk_train.npz'))
    val = dict(np.load(f'{DATA}pymunk_val.npz'))
    states = np.unique(train['group'])
    for share in (0.25, 0.5, 1.0):
        keep = np.isin(train['group'], states[:int(len(states) * share)])
        part = {k: v[keep] for k, v in train.items()}
        for steps in (1000, 4000):
            head = train_value_head(part['x'], part['y'], part['group'],
                                    ValueTraining(steps=steps, seed=0), progress=False)
            print(f'{share:.0%} of the pymunk 4k set, {steps} steps: validation',
                  scores(head.value(val['x']), val), 'training',
                  scores(head.value(part['x']), part), flush=True)


def rules() -> None:
    names = list(pod_value.FEATURES)
    for name, bag in VAL.items():
        d = dict(np.load(f'{DATA}{bag}.npz'))
        col = {f: d['x'][:, names.index(f)] for f in names}
        conf, sweep = 0.02 * col['confidence'], 0.02 * col['sweep']
        for label, v in (('geometric DLO + 0.02 x confidence (the planner)',
                          col['geometric_dlo_m'] + conf),
                         ('... - 0.02 m per sweep', col['geometric_dlo_m'] + conf - sweep),
                         ('capacity DLO + 0.02 x confidence', col['capacity_dlo_m'] + conf),
                         ('... - 0.02 m per sweep', col['capacity_dlo_m'] + conf - sweep),
                         ('free width of the predicted masks', col['pred_free_m'])):
            print(f'{name}: {label}', scores(v, d))


def _box(box, r: int = 64) -> np.ndarray:
    m = np.zeros((r, r), np.float32)
    if box is not None:
        x0, y0, x1, y1 = box
        m[int(y0 * r):max(int(y0 * r) + 1, int(np.ceil(y1 * r))),
          int(x0 * r):max(int(x0 * r) + 1, int(np.ceil(x1 * r)))] = 1
    return m


def cnn_arrays(bag: str, px: float) -> dict:
    """Per candidate (pre occupancy, CP+G post occupancy, placement box, sweep box)."""
    states, _ = branched_states([DATA + bag], induct_px_per_m=px)
    x, y, group, mode = [], [], [], []
    for g, s in enumerate(states):
        posts, _ = cpg_posts(s.pre_slots, s.item, s.candidates, s.query.bin_width_m)
        pre = s.pre_slots.any(0).astype(np.float32)
        for k, c in enumerate(s.candidates):
            x.append(np.stack([pre, posts[k].any(0), _box(c.placement_box),
                               _box(c.sweep_box)]).astype(np.uint8))
            group.append(g)
            mode.append(int(c.mode))
        y += list(s.realized)
    return {'x': np.array(x), 'y': np.array(y), 'group': np.array(group),
            'mode': np.array(mode)}


class Net(nn.Module):
    def __init__(self, channels: int = 4, w: int = 32) -> None:
        super().__init__()
        self.f = nn.Sequential(nn.Conv2d(channels, w, 3, 2, 1), nn.SiLU(),
                               nn.Conv2d(w, w, 3, 2, 1), nn.SiLU(),
                               nn.Conv2d(w, 2 * w, 3, 2, 1), nn.SiLU(),
                               nn.Conv2d(2 * w, 2 * w, 3, 2, 1), nn.SiLU())
        self.h = nn.Sequential(nn.Linear(2 * w * 10, 128), nn.SiLU(), nn.Linear(128, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.f(x)   # (B, 2w, 4, 4): pooled, and per column band
        return self.h(torch.cat([z.mean((2, 3)), z.amax((2, 3)), z.mean(2).flatten(1),
                                 z.amax(2).flatten(1)], 1)).squeeze(-1)


def cnn(steps: int = 1500, temperature: float = 0.01) -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    train = concat_plain([cnn_arrays('pymunk_train16k', 400.0),
                          cnn_arrays('bullet_train', 300.0)])
    val = {'pymunk 6000': cnn_arrays('pymunk_val', 400.0),
           'bullet 7200': cnn_arrays('bullet_val', 300.0)}
    x = torch.from_numpy(train['x'].astype(np.float32))
    y = torch.from_numpy(train['y'].astype(np.float32))
    states = [np.nonzero(train['group'] == g)[0] for g in np.unique(train['group'])]
    states = [s for s in states if len(s) >= 2]
    k = max(len(s) for s in states)
    pad = np.array([np.pad(s, (0, k - len(s)), constant_values=-1) for s in states])
    net = Net()
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    for _ in range(steps):
        b = pad[rng.choice(len(pad), 64, replace=False)]
        mask = torch.from_numpy(b >= 0)
        idx = torch.from_numpy(np.where(b >= 0, b, 0))
        xb = x[idx.flatten()]
        if rng.random() < 0.5:
            xb = xb.flip(-1)       # a mirrored bin ranks the same
        pred, yb = net(xb).view(b.shape), y[idx]
        target = torch.softmax((yb / temperature).masked_fill(~mask, -1e9), -1)
        logp = torch.log_softmax((pred / temperature).masked_fill(~mask, -1e9), -1)
        listwise = -(target * logp).masked_fill(~mask, 0).sum(-1).mean()
        mse = ((pred - yb) ** 2).masked_fill(~mask, 0).sum() / mask.sum()
        loss = listwise + mse / temperature ** 2 * 0.01
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        for name, d in val.items():
            xv = torch.from_numpy(d['x'].astype(np.float32))
            v = 0.5 * (net(xv) + net(xv.flip(-1))).numpy()
            print(name, 'CNN', scores(v, d))


def concat_plain(parts: list[dict]) -> dict:
    out: dict[str, list] = {}
    offset = 0
    for d in parts:
        for key in ('x', 'y', 'group', 'mode'):
            out.setdefault(key, []).append(d[key] + (offset if key == 'group' else 0))
        offset += int(d['group'].max()) + 1
    return {k: np.concatenate(v) for k, v in out.items()}


def outcomes() -> None:
    for name, bag in VAL.items():
        groups: dict[str, list] = {}
        for e in iter_events(DATA + bag):
            groups.setdefault(e.branch.group_id, []).append(e)
        agree, rho, anyfail = [], [], []
        for members in groups.values():
            if len(members) < 2:
                continue
            ok = np.array([e.success for e in members])
            again = np.array([e.branch.repeat_success for e in members])
            dlo = np.array([e.lo_after_m - e.lo_before_m for e in members])
            dlo_again = np.array([e.branch.repeat_lo_after_m - e.lo_before_m for e in members])
            agree.append(float((ok == again).mean()))
            anyfail.append(float((~ok).any()))
            both = ok & again
            if both.sum() >= 2 and np.ptp(dlo[both]) > 1e-9 and np.ptp(dlo_again[both]) > 0:
                rho.append(spearmanr(dlo[both], dlo_again[both])[0])
        print(f'{name}: {len(agree)} states; a failing branch in {np.mean(anyfail):.0%}; '
              f'success agrees with the repeat in {np.mean(agree):.1%}; Spearman of the DLO '
              f'of the successful branches with their repeats {np.nanmean(rho):.2f}')


if __name__ == '__main__':
    torch.set_num_threads(2)
    {'heads': heads, 'curve': curve, 'rules': rules, 'cnn': cnn,
     'outcomes': outcomes}[sys.argv[1]]()
