# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Metrics, plots and report of the pod protocol (`forest plan-eval --pod`)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.figure import Figure
import numpy as np
from scipy.stats import spearmanr

from forest_model.evaluation.closed_loop_report import draw_intent
from forest_model.evaluation.pod import HEURISTICS, PodStow
from forest_model.evaluation.render import cell

__all__ = ['LABELS', 'plot_pod_bars', 'plot_pod_sequence', 'pod_metrics', 'pod_rows', 'ranking',
           'write_pod_report']

LABELS = {'random': 'random', 'heuristic_emptiest': 'emptiest bin, leftmost',
          'heuristic_first_fit': 'first fit, leftmost', 'heuristic_best_fit': 'best fit',
          'cp_gravity': 'CP+G', 'dlo_cpg': 'DLO predictor on CP+G',
          'forest': 'FOREST (planner)', 'oracle': 'oracle', 'oracle_lo': 'oracle (LO value)'}
#: per-pod metrics: key -> (label, unit)
POD_METRICS = {'items_per_pod': ('items stowed per pod', ''),
               'failed_per_100': ('failed stows per 100 stows', ''),
               'lo_left_m': ('LO left in the open bins', 'm'),
               'stows_per_pod': ('stows per pod', '')}


def _interval(stat, n: int, resamples: int, rng: np.random.Generator) -> dict:
    point = stat(np.arange(n))
    boot = np.array([stat(rng.integers(n, size=n)) for _ in range(resamples)])
    boot = boot[np.isfinite(boot)]
    lo, hi = np.percentile(boot, [2.5, 97.5]) if boot.size else (np.nan, np.nan)
    return {'mean': float(point), 'lo': float(lo), 'hi': float(hi)}


def _per_pod(stows: Sequence[PodStow], summaries: Sequence[Mapping], policy: str,
             pods: Sequence[int]) -> dict[str, np.ndarray]:
    by = {s['pod']: s for s in summaries if s['policy'] == policy}
    return {'items_per_pod': np.array([by[p]['items'] for p in pods], float),
            'failed': np.array([by[p]['failed'] for p in pods], float),
            'stows_per_pod': np.array([by[p]['stows'] for p in pods], float),
            'lo_left_m': np.array([by[p]['lo_end_m'] for p in pods], float),
            'seconds': np.array([by[p].get('seconds', np.nan) for p in pods], float)}


def pod_metrics(stows: Sequence[PodStow], summaries: Sequence[Mapping], *,
                resamples: int = 2000, seed: int = 0) -> dict:
    """Per-policy metrics with 95 % bootstrap intervals over pods, and the paired differences
    to the best heuristic and to the oracle (resampled pod by pod, the same pods for all).

    :returns: {'pods', 'pod': {policy: {items_per_pod, failed_per_100, lo_left_m,
        stows_per_pod, decision_ms_median: {mean, lo, hi}, ...}}, 'best_heuristic',
        'vs_best_heuristic': {policy: {items_per_pod, failed_per_100: {mean, lo, hi}}},
        'vs_oracle': {...}, 'oracle_gain_share': {policy: {mean, lo, hi}}}.
    """
    policies = list(dict.fromkeys(s['policy'] for s in summaries))
    pods = sorted({s['pod'] for s in summaries})
    n = len(pods)
    rng = np.random.default_rng(seed)
    per = {p: _per_pod(stows, summaries, p, pods) for p in policies}
    decision = {p: [np.array([s.decision_ms for s in stows if s.policy == p and s.pod == q])
                    for q in pods] for p in policies}

    def failed_rate(p: str, idx: np.ndarray) -> float:
        return 100.0 * per[p]['failed'][idx].sum() / max(per[p]['stows_per_pod'][idx].sum(), 1)

    def median_ms(p: str, idx: np.ndarray) -> float:
        pooled = np.concatenate([decision[p][i] for i in idx])
        return float(np.median(pooled)) if pooled.size else np.nan

    out: dict = {'pods': n, 'pod': {}}
    for p in policies:
        mine = [s for s in stows if s.policy == p]
        entry = {k: _interval(lambda idx, k=k, p=p: float(np.mean(per[p][k][idx])), n,
                              resamples, rng)
                 for k in ('items_per_pod', 'lo_left_m', 'stows_per_pod')}
        entry['failed_per_100'] = _interval(lambda idx, p=p: failed_rate(p, idx), n,
                                            resamples, rng)
        entry['decision_ms_median'] = _interval(lambda idx, p=p: median_ms(p, idx), n,
                                                resamples, rng)
        entry['seconds_per_pod'] = float(np.nanmean(per[p]['seconds']))
        entry['stows'] = len(mine)
        entry['sweep_share'] = float(np.mean([s.mode == 'sweep' for s in mine])) if mine else 0.0
        entry['failure_reasons'] = dict(Counter(s.reason for s in mine if not s.success))
        entry['end_reasons'] = dict(Counter(s['end'] for s in summaries if s['policy'] == p))
        out['pod'][p] = entry
    heuristics = [h for h in HEURISTICS if h in per]
    best = (max(heuristics, key=lambda h: per[h]['items_per_pod'].mean())
            if heuristics else None)
    out['best_heuristic'] = best

    def paired(ref: str) -> dict:
        return {p: {'items_per_pod': _interval(
                        lambda idx, p=p: float(np.mean(per[p]['items_per_pod'][idx]
                                                       - per[ref]['items_per_pod'][idx])),
                        n, resamples, rng),
                    'failed_per_100': _interval(
                        lambda idx, p=p: failed_rate(p, idx) - failed_rate(ref, idx), n,
                        resamples, rng)}
                for p in policies if p != ref}
    if best is not None:
        out['vs_best_heuristic'] = paired(best)
    if 'oracle' in per:
        out['vs_oracle'] = paired('oracle')
    if any(s.oracle_values for s in stows):
        out['ranking'] = ranking(stows)
    if best is not None and 'oracle' in per:
        def share(p: str, idx: np.ndarray) -> float:
            gain = np.mean(per['oracle']['items_per_pod'][idx] - per[best]['items_per_pod'][idx])
            mine = np.mean(per[p]['items_per_pod'][idx] - per[best]['items_per_pod'][idx])
            return float(mine / gain) if gain > 0 else np.nan
        out['oracle_gain_share'] = {p: _interval(lambda idx, p=p: share(p, idx), n,
                                                 resamples, rng)
                                    for p in policies if p not in ('oracle', best)}
    return out


#: The pod's fill before a stow (occupied share of its opening width), as ranking splits it.
FILL_BUCKETS = (('fill < 0.5', -1.0, 0.5), ('fill 0.5-0.7', 0.5, 0.7), ('fill >= 0.7', 0.7, 2.0))


def ranking(stows: Sequence[PodStow]) -> dict:
    """Every judged decision of each policy against the oracle's values of all candidates at
    its state: mean regret (m of capacity LO), per-stow Spearman of the policy's values with
    the oracle's, top-1 agreement; by the mode of the oracle's best candidate, by the pod's
    fill before the stow (FILL_BUCKETS) and in all."""
    out: dict = {}
    for p in dict.fromkeys(s.policy for s in stows):
        rows: dict[str, list] = {'direct_insert': [], 'sweep_insert': [],
                                 **{name: [] for name, _, _ in FILL_BUCKETS}, 'all': []}
        for s in stows:
            if s.policy != p or len(s.oracle_values) < 2:
                continue
            o = np.asarray(s.oracle_values)
            best = int(np.argmax(o))
            rho = np.nan
            if len(s.values) == len(o) and np.ptp(s.values) > 0 and np.ptp(o) > 0:
                rho = float(spearmanr(s.values, o)[0])
            row = (float(o[best] - o[s.choice]), rho, float(s.choice == best))
            rows['all'].append(row)
            rows['sweep_insert' if s.modes[best] == 1 else 'direct_insert'].append(row)
            rows[next(n for n, lo, hi in FILL_BUCKETS if lo <= s.pod_fill < hi)].append(row)
        out[p] = {mode: ({'stows': len(r), 'regret_m': float(np.mean([x[0] for x in r])),
                          'spearman': float(np.nanmean([x[1] for x in r]))
                          if any(np.isfinite(x[1]) for x in r) else None,
                          'top1': float(np.mean([x[2] for x in r]))} if r else {'stows': 0})
                  for mode, r in rows.items()}
    return out


def _ci(entry: Mapping, digits: int = 2) -> str:
    low, high = cell(entry['lo'], digits), cell(entry['hi'], digits)
    return f'{cell(entry["mean"], digits)} [{low}, {high}]'


def plot_pod_bars(metrics: Mapping, path: str | Path) -> Path:
    """Items per pod and failed stows per 100, each policy with its 95 % interval."""
    names = list(metrics['pod'])
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2)
    x = np.arange(len(names))
    for ax, key in zip(axes, ('items_per_pod', 'failed_per_100')):
        e = [metrics['pod'][p][key] for p in names]
        mean = np.array([v['mean'] for v in e], float)
        err = np.array([[v['mean'] - v['lo'] for v in e], [v['hi'] - v['mean'] for v in e]])
        ax.bar(x, np.nan_to_num(mean), yerr=np.nan_to_num(err), capsize=3,
               color=['tab:red' if p.startswith('oracle') else 'tab:green' if p == 'forest'
                      else 'tab:blue' if p == metrics.get('best_heuristic') else 'tab:gray'
                      for p in names])
        ax.set_xticks(x, [LABELS.get(p, p) for p in names], rotation=30, ha='right',
                      fontsize=8)
        ax.set_title(f'{POD_METRICS[key][0]} (95% CI over {metrics["pods"]} pods)',
                     fontsize=10)
        ax.grid(axis='y', alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def plot_pod_sequence(frames: Mapping[str, Sequence[tuple]], pod: int, path: str | Path,
                      max_stows: int = 12) -> Path:
    """One row per policy: the chosen bin before each of the pod's first stows, with the
    chosen placement (yellow) and sweep (cyan) box, titled with the bin and the outcome."""
    names = list(frames)
    cols = min(max_stows, max((len(f) for f in frames.values()), default=1)) or 1
    fig = Figure(figsize=(1.9 * cols, 2.2 * len(names) + 0.4))
    axes = np.asarray(fig.subplots(len(names), cols, squeeze=False))
    for i, name in enumerate(names):
        for j, ax in enumerate(axes[i]):
            ax.set_axis_off()
            if j >= len(frames[name]):
                continue
            b, rgb, intent, ok = frames[name][j]
            ax.imshow(rgb)
            draw_intent(ax, intent, rgb.shape[:2])
            ax.set_title(f'stow {j + 1}: bin {b}' + ('' if ok else '\nFAILED'), fontsize=7)
        axes[i][0].text(-0.08, 0.5, LABELS.get(name, name), transform=axes[i][0].transAxes,
                        rotation=90, ha='right', va='center', fontsize=8)
    fig.suptitle(f'pod {pod}: the same bins, items and noise in every row (the chosen bin '
                 'before each stow)', fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def write_pod_report(out_dir: str | Path, metrics: Mapping, plots: Sequence[str]) -> Path:
    """DIR/report.md: the protocol, the table with intervals, the paired differences."""
    proto = metrics['protocol']
    best = metrics.get('best_heuristic')
    lines = ['# Pod protocol: which bin, and how', '',
             f'`{proto["command"]}`', '',
             f'{metrics["pods"]} pods of {proto["bins"]} bins ({proto["engine"]}, world '
             f'{proto["family"]}, seed {proto["seed"]}), at most {proto["budget"]} stows per '
             f'pod; every policy on the same pods, items and execution noise. Candidates: '
             f'{proto["positions"]} direct inserts and {proto["sweeps"]} sweeps per bin that '
             'can take the item. FOREST: ' + proto['forest'] + '. Oracle: executes every '
             f'candidate of every bin with {proto["oracle_seeds"]} noise seed(s) of its own and '
             'ranks by the realized change of capacity LO. Choice rule of FOREST and CP+G: '
             f'{proto["objective"]}.', '',
             '| policy | items per pod | minus best heuristic | failed per 100 stows | '
             'LO left (m) | decision ms (median) |', '|---|---|---|---|---|---|']
    for p, e in metrics['pod'].items():
        diff = metrics.get('vs_best_heuristic', {}).get(p)
        lines.append(f'| {LABELS.get(p, p)} | {_ci(e["items_per_pod"])} | '
                     f'{_ci(diff["items_per_pod"]) if diff else "-"} | '
                     f'{_ci(e["failed_per_100"], 1)} | {_ci(e["lo_left_m"])} | '
                     f'{cell(e["decision_ms_median"]["mean"], 0)} |')
    lines += ['', f'Best heuristic: {LABELS.get(best, best)}. Intervals: 95 % percentile '
              'bootstrap over pods, paired (the same pods resampled for both policies).']
    if 'oracle_gain_share' in metrics:
        lines += ['', "## Share of the oracle's gain over the best heuristic", '',
                  '| policy | share |', '|---|---|']
        for p, e in metrics['oracle_gain_share'].items():
            lines.append(f'| {LABELS.get(p, p)} | {_ci(e)} |')
    if 'ranking' in metrics:
        lines += ['', '## Where the ranking loses', '',
                  "Every decision judged by the oracle's values of all candidates at its state "
                  "(regret: best minus chosen, m of capacity LO; Spearman of the policy's "
                  "values with the oracle's, per stow; top-1: the oracle's best chosen), by "
                  "the mode of the oracle's best candidate and by the pod's fill before the "
                  'stow.', '',
                  '| policy | stows of | stows | regret (m) | Spearman | top-1 |',
                  '|---|---|---|---|---|---|']
        for p, by in metrics['ranking'].items():
            for mode, e in by.items():
                if e.get('stows'):
                    lines.append(f'| {LABELS.get(p, p)} | {mode} | {e["stows"]} | '
                                 f'{cell(e["regret_m"], 4)} | {cell(e["spearman"], 2)} | '
                                 f'{cell(e["top1"], 2)} |')
    cost = metrics.get('cost', {})
    if cost:
        lines += ['', '## Cost', '', f'Whole run: {metrics["seconds"]:.0f} s with '
                  f'{proto["workers"]} worker(s). Seconds per pod and policy (one worker): '
                  + ', '.join(f'{LABELS.get(p, p)} {v:.1f}' for p, v in cost.items()) + '.']
    lines += ['', *[f'![{Path(p).stem}]({Path(p).name})' for p in plots], '']
    path = Path(out_dir) / 'report.md'
    path.write_text('\n'.join(lines))
    return path


def pod_rows(metrics: Mapping) -> list[str]:
    """docs/results.md's pod table rows of one run (its header: ``POD_HEADER``): per policy
    items per pod, minus the best heuristic (paired interval), failed stows per 100, decision
    time."""
    proto = metrics['protocol']
    where = (f'{proto["engine"]} seed {proto["seed"]}, {metrics["pods"]} pods x '
             f'{proto["bins"]} bins')
    rows = []
    for p in ('random', metrics['best_heuristic'], 'cp_gravity', 'dlo_cpg', 'forest', 'oracle'):
        if p not in metrics['pod']:
            continue
        e = metrics['pod'][p]
        d = metrics.get('vs_best_heuristic', {}).get(p)
        rows.append(f'| {where} | {LABELS.get(p, p)} | {_ci(e["items_per_pod"])} | '
                    f'{_ci(d["items_per_pod"]) if d else "-"} | '
                    f'{cell(e["failed_per_100"]["mean"], 1)} | '
                    f'{cell(e["decision_ms_median"]["mean"], 0)} |')
    return rows


#: The header of docs/results.md's pod table (pod_rows).
POD_HEADER = ('| pods | policy | items per pod | minus best heuristic | failed per 100 stows | '
              'decision ms |\n|---|---|---|---|---|---|')
