# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Closed-loop planning figures: per-policy metrics with 95% bootstrap intervals over bins,
the share of the oracle's gain over random, the first-stow regret, report.md and the plot.

Every policy runs on the same bins, so intervals of differences and of gain shares come from
a paired bootstrap: one resample of bin indices is applied to every policy at once.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
import numpy as np
from scipy.stats import spearmanr

from forest_model.evaluation.closed_loop import (
    RENDER,
    ClosedLoopConfig,
    StowRecord,
    execute_from,
    seeded,
)
from forest_model.evaluation.render import cell
from forest_model.planning import Objective
from forest_model.sim.family import BASE
from forest_model.sim.pymunk.catalogue import ItemSpec
from forest_model.sim.pymunk.engine import world_pieces
from forest_model.sim.pymunk.render import render_bin
from forest_model.sim.pymunk.world import StowWorld
from forest_model.types import StowIntent, StowMode

__all__ = ['BIN_METRICS', 'DIFFERENCE_METRICS', 'REFERENCES', 'closed_loop_metrics', 'draw_intent',
           'example_bin', 'plot_bin_sequence', 'plot_closed_loop', 'write_closed_loop_report']

#: Per-bin metric -> (label, unit). Means over bins; DLO and score are per-stow means of a bin.
BIN_METRICS = {
    'items_per_bin': ('items stowed per bin', ''),
    'failed_per_bin': ('failed stows per bin', ''),
    'dlo_per_stow_m': ('realized DLO per stow', 'm'),
    'score_per_stow_m': ('score per stow (failed: -LO before)', 'm'),
    'lo_end_m': ('LO left at the end', 'm'),
    'stows_per_bin': ('stows per bin', ''),
}
#: Policies the others are compared with bin by bin (paired), and on what.
REFERENCES = ('heuristic', 'cp_gravity', 'dlo_cpg')
DIFFERENCE_METRICS = ('items_per_bin', 'failed_per_bin', 'dlo_per_stow_m', 'lo_end_m')
_LABELS = {'random': 'random', 'heuristic': 'heuristic (leftmost)', 'cp_gravity': 'CP+G DLO',
           'dlo_cpg': 'DLO predictor on CP+G', 'forest': 'FOREST (planner 2 x 4)',
           'forest_geometric': 'FOREST masks, geometric DLO',
           'forest_node': 'FOREST (node sampling)', 'oracle': 'oracle'}


def _interval(stat: Callable[[np.ndarray], float], n: int, resamples: int,
              rng: np.random.Generator) -> dict:
    """Point value and 95% percentile bootstrap interval of stat(bin indices)."""
    point = stat(np.arange(n))
    boot = np.array([stat(rng.integers(n, size=n)) for _ in range(resamples)])
    boot = boot[np.isfinite(boot)]
    low, high = (np.percentile(boot, [2.5, 97.5]) if boot.size else (np.nan, np.nan))
    return {'mean': float(point), 'low': float(low), 'high': float(high)}


def _mean_interval(values: np.ndarray, resamples: int, rng: np.random.Generator) -> dict:
    return _interval(lambda idx: _nanmean(values[idx]), len(values), resamples, rng)


def _ratio_interval(num: np.ndarray, den: np.ndarray, resamples: int,
                    rng: np.random.Generator) -> dict:
    return _interval(lambda idx: num[idx].sum() / max(den[idx].sum(), 1), len(num), resamples,
                     rng)


def _median_interval(per_bin: Sequence[np.ndarray], resamples: int, rng: np.random.Generator
                     ) -> dict:
    def median(idx: np.ndarray) -> float:
        pooled = np.concatenate([per_bin[i] for i in idx])
        return float(np.median(pooled)) if pooled.size else np.nan
    return _interval(median, len(per_bin), resamples, rng)


def _difference_interval(a: np.ndarray, b: np.ndarray, resamples: int,
                         rng: np.random.Generator) -> dict:
    return _interval(lambda idx: _nanmean(a[idx]) - _nanmean(b[idx]), len(a), resamples, rng)


def _per_bin(records: Sequence[StowRecord], summaries: Sequence[Mapping], policy: str,
             bins: Sequence[int]) -> dict[str, np.ndarray]:
    by_bin = {s['bin_index']: s for s in summaries if s['policy'] == policy}
    stows: dict[int, list[StowRecord]] = {b: [] for b in bins}
    for r in records:
        if r.policy == policy:
            stows[r.bin_index].append(r)

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else np.nan
    return {
        'items_per_bin': np.array([by_bin[b]['items'] for b in bins], float),
        'failed_per_bin': np.array([by_bin[b]['failed'] for b in bins], float),
        'dlo_per_stow_m': np.array([mean([r.dlo_m for r in stows[b]]) for b in bins]),
        'score_per_stow_m': np.array([mean([r.score_m for r in stows[b]]) for b in bins]),
        'lo_end_m': np.array([by_bin[b]['lo_end_m'] for b in bins], float),
        'stows_per_bin': np.array([by_bin[b]['stows'] for b in bins], float),
    }


def _nanmean(a: np.ndarray) -> float:
    return float(np.nanmean(a)) if np.isfinite(a).any() else np.nan


def closed_loop_metrics(records: Sequence[StowRecord], summaries: Sequence[Mapping], *,
                        resamples: int = 2000, seed: int = 0) -> dict:
    """Per-policy metrics, oracle gain shares and first-stow regret (JSON-ready).

    :returns: {'bins', 'policies': {name: {metric: {'mean', 'low', 'high'}, ...}},
        'oracle_gain_share': {name: {'items_per_bin', 'dlo_per_stow_m': {...}}},
        'paired_difference': {reference: {name: {metric: {...}}}},
        'first_stow' and 'all_stows': {name: {'regret_m', ...}} (see _decisions)}.
    """
    policies = list(dict.fromkeys(s['policy'] for s in summaries))
    bins = sorted({s['bin_index'] for s in summaries})
    n = len(bins)
    rng = np.random.default_rng(seed)
    per = {p: _per_bin(records, summaries, p, bins) for p in policies}
    out: dict = {'bins': n, 'policies': {}, 'oracle_gain_share': {}}
    for p in policies:
        entry: dict = {k: _mean_interval(v, resamples, rng) for k, v in per[p].items()}
        mine = [r for r in records if r.policy == p]
        fails = np.array([sum(not r.success for r in mine if r.bin_index == b) for b in bins])
        counts = np.array([sum(r.bin_index == b for r in mine) for b in bins])
        entry['failure_rate'] = _ratio_interval(fails, counts, resamples, rng)
        entry['decision_ms_median'] = _median_interval(
            [np.array([r.decision_ms for r in mine if r.bin_index == b]) for b in bins],
            resamples, rng)
        entry['stows'] = len(mine)
        entry['sweep_share'] = (sum(r.mode == 'sweep' for r in mine) / len(mine)
                                if mine else np.nan)
        entry['failure_reasons'] = dict(Counter(r.reason for r in mine if not r.success))
        entry['end_reasons'] = dict(Counter(s['end'] for s in summaries if s['policy'] == p))
        out['policies'][p] = entry
    if 'random' in per and 'oracle' in per:
        for p in policies:
            out['oracle_gain_share'][p] = {
                k: _interval(lambda idx, k=k, p=p: _share(per, p, k, idx), n, resamples, rng)
                for k in ('items_per_bin', 'dlo_per_stow_m')}
    out['paired_difference'] = {
        ref: {p: {k: _difference_interval(per[p][k], per[ref][k], resamples, rng)
                  for k in DIFFERENCE_METRICS} for p in policies if p != ref}
        for ref in REFERENCES if ref in per}
    out['first_stow'] = _decisions(records, policies, bins, resamples, rng, first_only=True)
    out['all_stows'] = _decisions(records, policies, bins, resamples, rng, first_only=False)
    return out


def _share(per: Mapping, policy: str, key: str, idx: np.ndarray) -> float:
    r, o, p = (_nanmean(per[name][key][idx]) for name in ('random', 'oracle', policy))
    return (p - r) / (o - r) if abs(o - r) > 1e-12 else np.nan


def _decisions(records: Sequence[StowRecord], policies: Sequence[str], bins: Sequence[int],
               resamples: int, rng: np.random.Generator, *, first_only: bool) -> dict:
    """Every pick judged by the oracle's values at its own state (StowRecord.oracle_values).

    Per bin the mean over its stows (step 0 only with first_only: the same state for every
    policy), then means over bins with intervals. A wrong pick is classed by the modes of
    the pick and of the oracle's best ('sweep instead of direct', ...), with its mean regret.
    """
    pos = {b: i for i, b in enumerate(bins)}
    out = {}
    for p in policies:
        mine = [r for r in records if r.policy == p and r.oracle_values
                and (r.step == 0 or not first_only)]
        if not mine:
            continue
        per: dict[str, list[list[float]]] = {k: [[] for _ in bins]
                                             for k in ('regret', 'agree', 'rho', 'bias')}
        kinds: dict[str, list[float]] = {}
        for r in mine:
            values = np.asarray(r.oracle_values)
            i, best = pos[r.bin_index], int(np.argmax(values))
            regret = float(values.max() - values[r.choice])
            per['regret'][i].append(regret)
            per['agree'][i].append(float(regret <= 1e-12))
            if r.values and p != 'oracle':
                per['bias'][i].append(r.values[r.choice] - r.dlo_m)
            if len(r.values) == len(values) > 2 and np.ptp(values) > 0 and np.ptp(r.values) > 0:
                per['rho'][i].append(float(spearmanr(r.values, values).statistic))
            if regret > 1e-12:
                their = 'sweep' if r.intents[best][0] > 0.5 else 'direct'
                kind = (f'wrong {their}' if their == r.mode else f'{r.mode} instead of {their}')
                kinds.setdefault(kind, []).append(regret)
        bin_means = {k: np.array([np.mean(v) if v else np.nan for v in lists])
                     for k, lists in per.items()}
        out[p] = {'stows': len(mine),
                  'regret_m': _mean_interval(bin_means['regret'], resamples, rng),
                  'picks_oracle_best': _mean_interval(bin_means['agree'], resamples, rng),
                  'rank_correlation': _mean_interval(bin_means['rho'], resamples, rng),
                  'chosen_value_minus_realized_m': _mean_interval(bin_means['bias'],
                                                                  resamples, rng),
                  'sweep_share': float(np.mean([r.mode == 'sweep' for r in mine])),
                  'wrong': {k: {'count': len(v), 'mean_regret_m': float(np.mean(v))}
                            for k, v in sorted(kinds.items())}}
    return out


def _f(v: object, digits: int = 3) -> str:
    return cell(v, digits)


def _ci(entry: Mapping, digits: int = 3) -> str:
    return f'{_f(entry["mean"], digits)} [{_f(entry["low"], digits)}, {_f(entry["high"], digits)}]'


def plot_closed_loop(metrics: Mapping, path: str | Path) -> Path:
    """Per-policy bars with 95% intervals: items, failed stows, realized DLO, LO left."""
    names = list(metrics['policies'])
    keys = ('items_per_bin', 'failed_per_bin', 'dlo_per_stow_m', 'lo_end_m')
    fig = Figure(figsize=(11, 7.5))
    axes = fig.subplots(2, 2).ravel()
    x = np.arange(len(names))
    for ax, key in zip(axes, keys):
        entries = [metrics['policies'][p][key] for p in names]
        mean = np.array([e['mean'] for e in entries], float)
        err = np.array([[e['mean'] - e['low'] for e in entries],
                        [e['high'] - e['mean'] for e in entries]], float)
        ax.bar(x, np.nan_to_num(mean), yerr=np.nan_to_num(err), capsize=3,
               color=['tab:red' if p == 'oracle' else 'tab:green' if p.startswith('forest')
                      else 'tab:gray' for p in names])
        label, unit = BIN_METRICS[key]
        ax.set_xticks(x, [_LABELS.get(p, p) for p in names], rotation=30, ha='right',
                      fontsize=8)
        ax.set_ylabel(f'{label} ({unit})' if unit else label)
        ax.set_title(f'{label} (95% CI over {metrics["bins"]} bins)', fontsize=10)
        ax.grid(axis='y', alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def example_bin(records: Sequence[StowRecord], policies: Sequence[str]) -> int | None:
    """The bin where the policies' item counts differ most (ties: more stows, lower index);
    None when no bin holds a stow of every policy."""
    per: dict[int, dict[str, list[StowRecord]]] = {}
    for r in records:
        per.setdefault(r.bin_index, {}).setdefault(r.policy, []).append(r)
    best, key = None, None
    for b, by in sorted(per.items()):
        if not all(by.get(p) for p in policies):
            continue
        items = [sum(r.success for r in by[p]) for p in policies]
        k = (max(items) - min(items), sum(len(by[p]) for p in policies), -b)
        if key is None or k > key:
            best, key = b, k
    return best


def plot_bin_sequence(records: Sequence[StowRecord], cfg: ClosedLoopConfig, bin_index: int,
                      policies: Sequence[str], path: str | Path) -> Path:
    """One row per policy: the bin before each stow with the chosen placement (and sweep)
    box drawn on it, then the bin after its last stow. Needs the records' snapshots
    (run_closed_loop(..., keep_snapshots=True)); the last post state is re-executed from its
    snapshot with the evaluation's own noise seed, so it is the state the policy left."""
    rows = {p: sorted((r for r in records if r.bin_index == bin_index and r.policy == p),
                      key=lambda r: r.step) for p in policies}
    if any(r.snapshot is None for rs in rows.values() for r in rs):
        raise ValueError('plot_bin_sequence: the records were kept without snapshots')
    cols = max(len(rs) for rs in rows.values()) + 1
    fig = Figure(figsize=(2.1 * cols, 2.3 * len(policies) + 0.4))
    axes = np.asarray(fig.subplots(len(policies), cols, squeeze=False))
    for i, policy in enumerate(policies):
        recs = rows[policy]
        images, titles, boxes = [], [], []
        world = None
        for r in recs:
            world = StowWorld.from_snapshot(r.snapshot, config=cfg.physics)
            images.append(_render(world, cfg, r.step))
            intent = StowIntent.from_vector(np.asarray(r.intents[r.choice], np.float32))
            boxes.append(intent)
            titles.append(f'stow {r.step + 1}: {r.mode}\nDLO {r.dlo_m:+.3f} m'
                          + ('' if r.success else ' FAILED'))
        if recs:
            last = recs[-1]
            intent = StowIntent.from_vector(np.asarray(last.intents[last.choice], np.float32))
            execute_from(world, last.snapshot, intent, ItemSpec.from_dict(last.item),
                         seeded(*last.noise_entropy))
            images.append(_render(world, cfg, last.step + 1))
            boxes.append(None)
            items = sum(r.success for r in recs)
            titles.append(f'after: {items} stowed\nLO {last.lo_after_m:.3f} m')
        for j, ax in enumerate(axes[i]):
            ax.set_axis_off()
            if j >= len(images):
                continue
            img = images[j]
            ax.imshow(img)
            if boxes[j] is not None:
                draw_intent(ax, boxes[j], img.shape[:2])
            ax.set_title(titles[j], fontsize=7)
        axes[i][0].text(-0.08, 0.5, _LABELS.get(policy, policy), transform=axes[i][0].transAxes,
                        rotation=90, ha='right', va='center', fontsize=8)
    fig.suptitle(f'bin {bin_index} of seed {cfg.seed}: the same items and noise for every row '
                 '(yellow: placement box, cyan: sweep box)', fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def draw_intent(ax: Axes, intent: StowIntent, size: tuple[int, int]) -> None:
    """The intent's placement box (yellow) and, for a sweep, its sweep box (cyan) on an
    image of ``size`` (h, w) shown in ``ax``."""
    h, w = size
    for box, colour in ((intent.placement_box, 'yellow'),
                        (intent.sweep_box if intent.mode == StowMode.SWEEP_INSERT else None,
                         'cyan')):
        if box is not None:
            x1, y1, x2, y2 = box
            ax.add_patch(Rectangle((x1 * w, y1 * h), (x2 - x1) * w, (y2 - y1) * h,
                                   fill=False, edgecolor=colour, linewidth=1.2))


def _render(world: StowWorld, cfg: ClosedLoopConfig, step: int) -> np.ndarray:
    rgb, _, _ = render_bin(world.bin, world_pieces(world), max(cfg.height_px, 96),
                           seeded(cfg.seed, step, RENDER))
    return rgb



def _decisions_md(table: Mapping, title: str) -> list[str]:
    lines = ['', f'## {title}', '',
             "Each pick scored by the oracle's mean score of every candidate at that state "
             '(its own noise seeds). Regret: best minus picked (m); rank correlation: Spearman '
             "between the policy's candidate values and the oracle's; value - realized: the "
             "policy's value of its pick minus the realized DLO (m, > 0: optimistic).", '',
             '| policy | stows | regret (m) | picks the best | rank correlation | '
             'value - realized (m) | sweep share | wrong picks (count, mean regret m) |',
             '|---|---|---|---|---|---|---|---|']
    for p, e in table.items():
        wrong = '; '.join(f'{k} {v["count"]} ({v["mean_regret_m"]:.3f})'
                          for k, v in e['wrong'].items()) or '-'
        lines.append(f'| {_LABELS.get(p, p)} | {e["stows"]} | {_ci(e["regret_m"])} | '
                     f'{_ci(e["picks_oracle_best"], 2)} | {_ci(e["rank_correlation"], 2)} | '
                     f'{_ci(e["chosen_value_minus_realized_m"])} | {_f(e["sweep_share"], 2)} '
                     f'| {wrong} |')
    return lines


def write_closed_loop_report(out_dir: str | Path, metrics: Mapping,
                             plots: Sequence[str] = ()) -> Path:
    """report.md: protocol, the per-policy table, oracle gain shares, first-stow regret."""
    proto = metrics['protocol']
    names = list(metrics['policies'])
    fill_max = proto.get('fill_max') or BASE.fill_max
    world = proto.get('family', 'base')
    fill = (f'the bins and fills of `forest sim --seed {proto["seed"]} --world {world}`'
            if fill_max == BASE.fill_max or (world != 'base' and not proto.get('fill_max')) else
            f'the bins of `forest sim --seed {proto["seed"]}`, pre-filled to 5-{fill_max:.0%} '
            'of the width')
    objective = proto.get('objective')
    terms = (f'Objective of the forest policies: {Objective(**objective).describe()} '
             '(forest_geometric: the same on the geometric DLO). ' if objective else '')
    lines = ['# Closed-loop planning in the simulator', '',
             f'Command: `{proto["command"]}`', '',
             f'Bins {proto["first_bin"]}..{proto["first_bin"] + proto["bins"] - 1} of seed '
             f'{proto["seed"]} ({fill}), '
             f'stow budget {proto["budget"]}, candidates: {proto["positions"]} direct + '
             f'{proto["sweeps"]} sweeps (`propose_candidates`), oracle over '
             f'{proto["oracle_seeds"]} noise seeds of its own. FOREST: {proto["forest"]}. '
             f'{terms}'
             'Every policy sees the same bins, items and execution-noise seeds; a bin ends '
             'when the item cannot fit even after a sweep, at the model capacity, after a '
             'failed stow, or at the budget. Means over bins with 95% bootstrap intervals '
             f'({metrics["seconds"]:.0f} s).', '',
             '| policy | ' + ' | '.join(BIN_METRICS[k][0] + (f' ({BIN_METRICS[k][1]})'
                                                         if BIN_METRICS[k][1] else '')
                                         for k in BIN_METRICS)
             + ' | failure rate per stow | sweep share | decision ms (median) |',
             '|---' * (len(BIN_METRICS) + 4) + '|']
    for p in names:
        e = metrics['policies'][p]
        lines.append(f'| {_LABELS.get(p, p)} | ' + ' | '.join(_ci(e[k]) for k in BIN_METRICS)
                     + f' | {_ci(e["failure_rate"])} | {_f(e["sweep_share"], 2)} | '
                     f'{_ci(e["decision_ms_median"], 1)} |')
    if metrics['oracle_gain_share']:
        lines += ['', "## Share of the oracle's gain over random", '',
                  '(policy - random) / (oracle - random), paired bootstrap over bins.', '',
                  '| policy | items per bin | realized DLO per stow |', '|---|---|---|']
        for p, e in metrics['oracle_gain_share'].items():
            lines.append(f'| {_LABELS.get(p, p)} | {_ci(e["items_per_bin"], 2)} | '
                         f'{_ci(e["dlo_per_stow_m"], 2)} |')
    if metrics.get('paired_difference'):
        lines += ['', '## Paired differences (policy - reference, same bins)', '',
                  '| policy | reference | ' + ' | '.join(BIN_METRICS[k][0]
                                                       for k in DIFFERENCE_METRICS) + ' |',
                  '|---|---|' + '---|' * len(DIFFERENCE_METRICS)]
        for ref, table in metrics['paired_difference'].items():
            for p, e in table.items():
                if p.startswith('forest') or p == 'oracle':
                    lines.append(f'| {_LABELS.get(p, p)} | {_LABELS.get(ref, ref)} | '
                                 + ' | '.join(_ci(e[k]) for k in DIFFERENCE_METRICS) + ' |')
    for scope, title in (('first_stow', 'First stow: the same state for every policy'),
                         ('all_stows', 'Every stow, judged at its own state')):
        if metrics.get(scope):
            lines += _decisions_md(metrics[scope], title)
    lines += ['', '## How bins ended and why stows failed', '']
    for p in names:
        e = metrics['policies'][p]
        lines.append(f'- {_LABELS.get(p, p)}: ends {e["end_reasons"]}; failures '
                     f'{e["failure_reasons"] or "none"}')
    lines += [''] + [f'![{Path(q).stem}]({Path(q).name})' for q in plots]
    path = Path(out_dir) / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path
