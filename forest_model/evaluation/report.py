# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""report.md (the paper's three tables, ours next to the paper's) and the PNG plots."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import math
from pathlib import Path

from matplotlib.patches import Rectangle
import numpy as np

from forest_model.evaluation.metrics import DIFFICULTY_BUCKETS, MODE_NAMES, SIZE_BUCKETS
from forest_model.evaluation.render import cell, colorize_slots, image_row, subplots
from forest_model.stage1.sample import Sample

__all__ = ['ITEM_WORDS', 'PAPER', 'headline_cells', 'headline_rows', 'write_plots',
           'write_report']

#: Numbers from the paper (forest_paper.tex): Table 1 (FOREST = FOREST-J), Table 2, Fig. 4
#: R^2 quoted in section 4.3, Table 4 (multi-stow, FOREST-J).
PAPER = {
    'post_iou': {
        'direct_insert': {
            'copy_paste': dict(n_iou=0.2846, o_iou=0.8563, small=0.1076, medium=0.2920,
                               large=0.4544, surprise=0.0079, non_obvious=0.3138,
                               obvious=0.6996),
            'cp_gravity': dict(n_iou=0.3632, o_iou=0.8563, small=0.2284, medium=0.3766,
                               large=0.4849, surprise=0.1034, non_obvious=0.3980,
                               obvious=0.7069),
            'forest': dict(n_iou=0.7021, o_iou=0.8536, small=0.5745, medium=0.7311,
                           large=0.8010, surprise=0.5569, non_obvious=0.7379, obvious=0.7920),
        },
        'sweep_insert': {
            'copy_paste': dict(n_iou=0.1214, o_iou=0.5287, small=0.0457, medium=0.1212,
                               large=0.1974, surprise=0.0065, non_obvious=0.2181,
                               obvious=0.6922),
            'cp_gravity': dict(n_iou=0.2167, o_iou=0.5287, small=0.1502, medium=0.2270,
                               large=0.2732, surprise=0.0857, non_obvious=0.3332,
                               obvious=0.7201),
            'forest': dict(n_iou=0.6422, o_iou=0.6906, small=0.5108, medium=0.6521,
                           large=0.7641, surprise=0.6117, non_obvious=0.6737, obvious=0.6561),
        },
    },
    'dlo': {
        'direct_insert': {'mae': {'gt': 0.0168, 'cp_gravity': 0.0225, 'forest': 0.0184},
                          'r2': {'forest': 0.83}},
        'sweep_insert': {'mae': {'gt': 0.0255, 'cp_gravity': 0.0353, 'forest': 0.0280},
                         'r2': {'cp_gravity': 0.37, 'forest': 0.68}},
    },
    'multistow': [  # step, count, CP+G, FOREST-J rollout, FOREST-J teacher forcing
        (1, 1581, 0.2868, 0.6992, 0.6993),
        (2, 1581, 0.2353, 0.6211, 0.6606),
        (3, 189, 0.2, 0.4980, 0.5810),
        (4, 16, 0.1393, 0.3871, 0.5471),
    ],
}

LABELS = {'copy_paste': 'Copy-Paste', 'cp_gravity': 'CP+G',
          'cp_gravity_node': "CP+G (node's item)", 'forest': 'FOREST',
          'forest_paper': 'FOREST (paper protocol)', 'placement': 'Placement prior (U-Net)',
          'gt': 'GT', 'heuristic': 'leftmost rule', 'dlo_cpg': 'DLO predictor on CP+G',
          'forest_learned': 'FOREST (learned DLO)', 'forest_value': 'FOREST + value head',
          'oracle': 'oracle (executes again)'}
#: What each protocol's new item is, in words.
ITEM_WORDS = {'induct': 'read from the induct station (the side view, else the top view with the '
                        'catalogue, else the top view), as foresight_node reads it',
              'post': "the post-stow mask canonicalized (the paper's proxy)"}
MODE_TITLES = {'direct_insert': 'Direct insert', 'sweep_insert': 'Sweep insert'}


def _post_iou_md(table: Mapping, methods: Sequence[str]) -> list[str]:
    lines = ['## Post-stow IoU (paper Table 1)', '',
             'Each cell: ours / paper. FOREST paper column = FOREST-J. Buckets within each '
             'mode: size by the 1/3, 2/3 quantiles of new-item area / bin area; difficulty by '
             'the copy-paste N-IoU (< 0.05 surprise, 0.05-0.60 non-obvious, > 0.60 obvious).',
             '']
    for mode, entry in table.items():
        paper = PAPER['post_iou'][mode]
        q1, q2 = entry['size_quantiles']
        lines += [f'### {MODE_TITLES[mode]} ({entry["count"]} events; size quantiles '
                  f'{cell(q1, 3)}, {cell(q2, 3)})', '',
                  '| Metric | n | ' + ' | '.join(LABELS.get(m, m) for m in methods) + ' |',
                  '|---|---|' + '---|' * len(methods)]
        rows = [('N-IoU', 'n_iou', entry['count'], lambda r: r['n_iou']),
                ('O-IoU', 'o_iou', entry['count'], lambda r: r['o_iou'])]
        rows += [(b.capitalize(), b, entry['bucket_counts']['size'][b],
                  lambda r, b=b: r['size'][b]) for b in SIZE_BUCKETS]
        rows += [(b.replace('_', '-').capitalize(), b, entry['bucket_counts']['difficulty'][b],
                  lambda r, b=b: r['difficulty'][b]) for b in DIFFICULTY_BUCKETS]
        for title, key, count, get in rows:
            cells = [f'{cell(get(entry["methods"][m]))} / {cell(paper.get(m, {}).get(key))}'
                     for m in methods]
            lines.append(f'| {title} | {count} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return lines


def _dlo_md(dlo: Mapping | None, methods: Sequence[str]) -> list[str]:
    lines = ['## DLO prediction (paper Table 2, Figure 4)', '']
    if not dlo:
        return lines + ['No DLO predictor given or shipped: rows omitted.', '']
    lines += ['MAE in meters between predicted and simulator DLO, ours / paper; regression '
              'y = a + b x of DLO predicted with swapped post masks (y) on DLO predicted with '
              'ground-truth post masks (x).', '']
    posts = ['gt', *methods]
    for mode, entry in dlo.items():
        paper = PAPER['dlo'][mode]
        lines += [f'### {MODE_TITLES[mode]} ({entry["count"]} events)', '',
                  '| Post mask | ' + ' | '.join(LABELS.get(p, p) for p in posts) + ' |',
                  '|---|' + '---|' * len(posts)]
        lines.append('| DLO MAE | ' + ' | '.join(
            f'{cell(entry["mae"][p])} / {cell(paper["mae"].get(p))}' for p in posts) + ' |')
        lines.append('| - GT | - | ' + ' | '.join(
            f'{cell(entry["increase_over_gt"][m])} / '
            f'{cell(_sub(paper["mae"].get(m), paper["mae"]["gt"]))}' for m in methods) + ' |')
        for key, title in (('slope', 'slope b'), ('intercept', 'intercept a'), ('r2', 'R^2')):
            cells = []
            for m in methods:
                ref = paper['r2'].get(m) if key == 'r2' else None
                cells.append(f'{cell(entry["fit"][m][key], 3)} / {cell(ref, 2)}')
            lines.append(f'| {title} | - | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return lines


def _sub(a, b):
    return None if a is None or b is None else a - b


def _multistow_md(ms: Mapping | None, methods: Sequence[str]) -> list[str]:
    lines = ['## Multi-stow reasoning (paper Table 4, Figure 5)', '']
    if ms is None:
        return lines + ['Not run (`--no-multistow`).', '']
    if not ms['steps']:
        return lines + ['No chains of two or more stows in the evaluated set.', '']
    lines += [f'{ms["chains"]} chains; N-IoU per step, ours (paper FOREST-J where it exists). '
              'TF = teacher forcing, RO = rollout (predicted masks + synthesized RGB), '
              'RO-real = rollout with real RGB.', '']
    heads = ['Step', 'Count (paper)']
    for m in methods:
        heads += [f'{LABELS.get(m, m)} TF', f'{LABELS.get(m, m)} RO']
        if m == 'forest':
            heads.append('FOREST RO-real')
    lines += ['| ' + ' | '.join(heads) + ' |', '|' + '---|' * len(heads)]
    paper = {row[0]: row for row in PAPER['multistow']}
    for row in ms['steps']:
        p = paper.get(row['step'])
        cells = [str(row['step']), f'{row["count"]} ({p[1] if p else "-"})']
        for m in methods:
            r = row[m]
            ref_tf = ref_ro = None
            if p and m == 'forest':
                ref_ro, ref_tf = p[3], p[4]
            if p and m == 'cp_gravity':
                ref_ro = p[2]
            cells += [f'{cell(r.get("teacher"))}' + (f' ({cell(ref_tf)})' if ref_tf else ''),
                      f'{cell(r.get("rollout"))}' + (f' ({cell(ref_ro)})' if ref_ro else '')]
            if m == 'forest':
                cells.append(cell(r.get('rollout_real_rgb')))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return lines + ['']


def _sets_md(metrics: Mapping, methods: Sequence[str]) -> list[str]:
    """Headline N-IoU / O-IoU of the test set and of the unseen world, side by side."""
    unseen = metrics['unseen']
    lines = ['## In-distribution and unseen world', '',
             f'Unseen world: {", ".join(unseen["bags"])} (induct scale '
             f'{unseen["induct_px_per_m"] or "default"} px/m; {unseen["events"]} events; full '
             f'report: [{unseen["report"]}]({unseen["report"]})). Each cell: N-IoU / O-IoU.', '',
             '| set | mode | n | ' + ' | '.join(LABELS.get(m, m) for m in methods) + ' |',
             '|---|---|---|' + '---|' * len(methods)]
    for name, table in (('test (--bags)', metrics['post_iou']), ('unseen world',
                                                                 unseen['post_iou'])):
        for mode, entry in table.items():
            got = entry['methods']
            cells = [f'{cell(got[m]["n_iou"], 3)} / {cell(got[m]["o_iou"], 3)}'
                     if m in got else '-' for m in methods]
            lines.append(f'| {name} | {MODE_TITLES[mode]} | {entry["count"]} | '
                         + ' | '.join(cells) + ' |')
    return lines + ['']


def headline_cells(entry: Mapping, mode: str) -> str:
    """One mode of a protocol's headline (runner.headline) as one table cell: FOREST vs
    CP+G N-IoU, the paired difference and its 95 % interval (README and report.md)."""
    if mode not in entry:
        return '-'
    e, d = entry[mode], entry[mode]['difference']
    return (f'{e["n_iou"]:.3f} vs {e["baseline_n_iou"]:.3f} ({d["mean"]:+.3f} '
            f'[{d["lo"]:+.3f}, {d["hi"]:+.3f}])')


def headline_rows(metrics: Mapping, name: str) -> list[str]:
    """Markdown rows ``| name, n stows | protocol | direct cell | sweep cell |`` of a metrics
    dict's headline, one per protocol (product first): docs/results.md's "Where it stands" table is
    made of these rows, and a test checks it against the committed metrics files."""
    head = metrics.get('headline') or {}
    rows = []
    for protocol in sorted(head, key=lambda p: p != 'product'):
        entry = head[protocol]
        n = sum(entry[m]['count'] for m in MODE_NAMES if m in entry)
        rows.append(f'| {name}, {n} | {protocol} | ' + ' | '.join(
            headline_cells(entry, mode) for mode in MODE_NAMES) + ' |')
    return rows


def _headline_md(metrics: Mapping) -> list[str]:
    """FOREST against its protocol's baseline per mode, with paired 95 % intervals."""
    sets = [('test (--bags)', metrics)]
    if metrics.get('unseen'):
        sets.append(('unseen world', metrics['unseen']))
    rows = [row for name, m in sets for row in headline_rows(m, name)]
    if not rows:
        return []
    return ['## Headline: FOREST against copy-paste + gravity', '',
            "Each protocol scores FOREST and CP+G on the same new item: the product's is "
            f"{ITEM_WORDS['induct']}; the paper's is {ITEM_WORDS['post']}. Each cell: FOREST "
            'vs CP+G N-IoU (mean difference [its paired 95 % bootstrap interval over bins]).',
            '', '| stows | protocol | direct insert | sweep insert |', '|---|---|---|---|',
            *rows, '']


def _reliability_md(rel: Mapping) -> list[str]:
    """Confidence against N-IoU: Spearman per mode and N-IoU by confidence decile."""
    if not rel:
        return []
    lines = ['## Confidence reliability', '',
             "How well a prediction's `confidence` ranks its N-IoU: Spearman's rank "
             'correlation, and the mean N-IoU in each decile of confidence (lowest first; '
             'each cell: mean confidence -> mean N-IoU).', '']
    for method, per_mode in rel.items():
        for mode, entry in per_mode.items():
            cells = ' | '.join(f'{cell(g["confidence"], 2)} -> {cell(g["n_iou"], 2)}'
                               for g in entry['groups'])
            lines += [f'- {LABELS.get(method, method)}, {MODE_TITLES[mode]} ({entry["count"]} '
                      f'events): Spearman {cell(entry["spearman"], 3)}', '',
                      '| ' + ' | '.join(f'd{i + 1}' for i in range(len(entry['groups'])))
                      + ' |', '|' + '---|' * len(entry['groups']), f'| {cells} |', '']
    return lines


def _ci(entry: Mapping, key: str, scale: float = 1.0, digits: int = 3) -> str:
    value, (lo, hi) = entry.get(key), entry.get('interval', {}).get(key, (None, None))
    if value is None:
        return '-'
    low, high = (None if v is None else v * scale for v in (lo, hi))
    return f'{cell(value * scale, digits)} [{cell(low, digits)}, {cell(high, digits)}]'


def _ranking_md(metrics: Mapping) -> list[str]:
    """The ranking tables of a branched bag (evaluation/ranking.py)."""
    ranking = metrics.get('ranking')
    if not ranking:
        return []
    detail = metrics.get('ranking_detail', {})
    info = detail.get('inputs', {})
    lines = ['## Ranking of the branches of one pre-stow state', '',
             f'{info.get("states", "?")} branched states (groups of >= 2 intents executed from '
             "one saved state); per state, each method's values of its candidates against "
             'the realized values (DLO, or minus the LO before on failure): Spearman, top-1 '
             '(picks a best branch), regret (m). Oracle: each branch executed once more with '
             f'independent noise. FOREST: {info.get("forest", "-")}. 95 % intervals over bins; '
             'states whose branches came out alike are left out.', '']
    for mode in ('all', 'direct_insert', 'sweep_insert'):
        lines += [f'**{mode.replace("_", " ")} candidates**', '',
                  '| method | states | Spearman | top-1 | regret (mm) |', '|---|---|---|---|---|']
        for m, per in ranking.items():
            e = per[mode]
            lines.append(f'| {LABELS.get(m, m)} | {e["states"]} | {_ci(e, "spearman")} | '
                         f'{_ci(e, "top1", digits=2)} | {_ci(e, "regret_m", 1000, 1)} |')
        lines.append('')
    by_fill = detail.get('by_fill', {})
    if by_fill:
        buckets = list(next(iter(by_fill.values())))
        lines += ['**By the pre-stow fill** (all candidates; Spearman / top-1, states)', '',
                  '| method | ' + ' | '.join(buckets) + ' |',
                  '|---|' + '---|' * len(buckets)]
        for m, per in by_fill.items():
            lines.append(f'| {LABELS.get(m, m)} | ' + ' | '.join(
                f'{cell(per[b]["spearman"], 2)} / {cell(per[b]["top1"], 2)} ({per[b]["states"]})'
                for b in buckets) + ' |')
        lines.append('')
    for name, d in detail.get('paired', {}).items():
        lines.append(f'- {name}, paired by state: top-1 {cell(d["top1"]["mean"], 2)} '
                     f'[{cell(d["top1"]["lo"], 2)}, {cell(d["top1"]["hi"], 2)}], regret '
                     f'{cell(d["regret_m"]["mean"] * 1000, 1)} mm '
                     f'[{cell(d["regret_m"]["lo"] * 1000, 1)}, '
                     f'{cell(d["regret_m"]["hi"] * 1000, 1)}]')
    return lines + ['']


def write_report(out_dir: str | Path, metrics: Mapping, plots: Sequence[str] = ()) -> Path:
    """Write out_dir/report.md from a metrics dict (see forest_model.evaluation.run)."""
    out = Path(out_dir)
    methods = list(metrics['methods'])
    info = metrics['inputs']
    lines = ['# FOREST evaluation', '',
             f'- bags: {", ".join(info["bags"])}',
             f'- events: {info["events"]} scored ({info["direct_insert"]} direct insert, '
             f'{info["sweep_insert"]} sweep insert; successful stows only, '
             f'{info.get("skipped_failed_stows", 0)} failed stows left out)',
             f'- checkpoint: {info.get("checkpoint") or "none (baselines only)"}',
             *[f'- {LABELS.get(m, m)}: {p["describe"]}; new item '
               f'{ITEM_WORDS.get(p.get("item", "post"), p.get("item"))}'
               + (f'; precision {p["precision"]}' if p.get('precision') else '')
               for m, p in info.get('protocols', {}).items()],
             f'- DLO predictor: {info.get("dlo") or "none"}',
             f'- wall time: {info["seconds"]:.1f} s', '']
    lines += _headline_md(metrics)
    if metrics.get('unseen'):
        lines += _sets_md(metrics, methods)
    lines += _reliability_md(metrics.get('reliability') or {})
    lines += _post_iou_md(metrics['post_iou'], methods)
    lines += _dlo_md(metrics.get('dlo'), [m for m in methods if m != 'copy_paste'])
    lines += _multistow_md(metrics.get('multistow'),
                           [m for m in methods if m != 'copy_paste'])
    lines += _ranking_md(metrics)
    if plots:
        lines += ['## Plots', ''] + [f'![{Path(p).stem}]({Path(p).name})' for p in plots] + ['']
    path = out / 'report.md'
    path.write_text('\n'.join(lines))
    return path


# --- plots ---------------------------------------------------------------------------------


def _plot_buckets(table: Mapping, methods: Sequence[str], path: Path) -> None:
    modes = list(table)
    fig, axes = subplots(len(modes), 2, figsize=(11, 3.6 * len(modes)), squeeze=False)
    width = 0.8 / len(methods)
    for row, mode in enumerate(modes):
        entry = table[mode]
        for col, (kind, buckets) in enumerate((('size', SIZE_BUCKETS),
                                                ('difficulty', DIFFICULTY_BUCKETS))):
            ax = axes[row][col]
            x = np.arange(len(buckets))
            for i, m in enumerate(methods):
                vals = [entry['methods'][m][kind][b] for b in buckets]
                ax.bar(x + (i - (len(methods) - 1) / 2) * width, np.nan_to_num(vals), width,
                       label=LABELS.get(m, m))
            counts = entry['bucket_counts'][kind]
            ax.set_xticks(x, [f'{b.replace("_", "-")}\n(n={counts[b]})' for b in buckets])
            ax.set_ylim(0, 1)
            ax.set_ylabel('N-IoU')
            ax.set_title(f'{MODE_TITLES[mode]}: N-IoU by {kind}')
            ax.grid(axis='y', alpha=0.3)
    axes[0][0].legend(loc='upper left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _plot_reliability(rel: Mapping, path: Path) -> bool:
    """Mean N-IoU against mean confidence per confidence decile, one panel per mode."""
    modes = [m for m in MODE_NAMES if any(m in per for per in rel.values())]
    if not modes:
        return False
    fig, axes = subplots(1, len(modes), figsize=(5.2 * len(modes), 4.2), squeeze=False)
    for ax, mode in zip(axes[0], modes):
        for method, per in rel.items():
            if mode not in per:
                continue
            g = per[mode]['groups']
            ax.plot([x['confidence'] for x in g], [x['n_iou'] for x in g], 'o-',
                    label=f'{LABELS.get(method, method)} (Spearman '
                          f'{cell(per[mode]["spearman"], 2)})')
        ax.plot([0, 1], [0, 1], ':', color='grey', lw=1)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel('confidence (decile mean)')
        ax.set_ylabel('N-IoU (decile mean)')
        ax.set_title(f'{MODE_TITLES[mode]}: confidence reliability')
        ax.grid(alpha=0.3)
        ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


#: the ranking plot's colours: every method but the oracle (red).
_RANK_COLORS = ('tab:blue', 'tab:orange', 'tab:olive', 'tab:green', 'tab:purple', 'tab:cyan',
                'tab:brown', 'tab:pink', 'tab:gray')


def _plot_ranking(ranking: Mapping, path: Path) -> None:
    """Per-state Spearman, top-1 and regret of every method with 95 % intervals, one group of
    bars per candidate mode; the oracle (the ceiling) in red."""
    keys = (('spearman', 'Spearman', 1.0), ('top1', 'top-1', 1.0), ('regret_m', 'regret (mm)',
                                                                     1000.0))
    modes = ('all', 'direct_insert', 'sweep_insert')
    names = list(ranking)
    fig, axes = subplots(1, len(keys), figsize=(5.2 * len(keys), 4.2), squeeze=False)
    width = 0.8 / len(names)
    for ax, (key, title, scale) in zip(axes[0], keys):
        for j, m in enumerate(names):
            x = np.arange(len(modes)) + (j - (len(names) - 1) / 2) * width
            mean = [(ranking[m][mode].get(key) or np.nan) * scale for mode in modes]
            ci = [ranking[m][mode].get('interval', {}).get(key, (None, None)) for mode in modes]
            err = np.array([[mu - (lo * scale if lo is not None else mu), (hi * scale
                             if hi is not None else mu) - mu] for mu, (lo, hi) in zip(mean, ci)]).T
            ax.bar(x, np.nan_to_num(mean), width, yerr=np.nan_to_num(err), capsize=2,
                   color='tab:red' if m == 'oracle' else _RANK_COLORS[j % len(_RANK_COLORS)],
                   label=LABELS.get(m, m))
        ax.set_xticks(np.arange(len(modes)), [MODE_TITLES.get(m, 'All') for m in modes])
        ax.set_title(title)
        ax.grid(alpha=0.3, axis='y')
    axes[0][0].legend(fontsize=7)
    fig.suptitle('Ranking of the branches of one pre-stow state (95 % intervals over bins)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _plot_dlo(dlo: Mapping, methods: Sequence[str], path: Path) -> None:
    modes = list(dlo)
    fig, axes = subplots(len(modes), len(methods), figsize=(4.6 * len(methods),
                                                                4.2 * len(modes)),
                             squeeze=False)
    for row, mode in enumerate(modes):
        pts = dlo[mode]['points']
        x = np.asarray(pts['gt'])
        for col, m in enumerate(methods):
            ax = axes[row][col]
            y = np.asarray(pts[m])
            fit = dlo[mode]['fit'][m]
            ax.scatter(x, y, s=10, alpha=0.6)
            lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
            grid = np.linspace(lo, hi, 10)
            ax.plot(grid, grid, 'k--', lw=1, label='y = x')
            if math.isfinite(fit['slope']):
                ax.plot(grid, fit['intercept'] + fit['slope'] * grid, 'r-', lw=1.5,
                        label=f'fit: b={fit["slope"]:.2f}, a={fit["intercept"]:.3f}, '
                              f'R2={fit["r2"]:.2f}')
            ax.set_xlabel('DLO pred. with GT post masks (m)')
            ax.set_ylabel(f'DLO pred. with {LABELS.get(m, m)} masks (m)')
            ax.set_title(MODE_TITLES[mode])
            ax.legend(fontsize=8, loc='upper left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _plot_multistow(ms: Mapping, methods: Sequence[str], path: Path) -> None:
    fig, ax = subplots(figsize=(7, 4.5))
    steps = [r['step'] for r in ms['steps']]
    styles = {'teacher': '--', 'rollout': '-', 'rollout_real_rgb': ':'}
    for m in methods:
        for mode, ls in styles.items():
            if mode not in ms['steps'][0][m]:
                continue
            if m != 'forest' and mode == 'rollout_real_rgb':
                continue
            ax.plot(steps, [r[m][mode] for r in ms['steps']], ls, marker='o',
                    label=f'{LABELS.get(m, m)} {mode.replace("_", " ")}')
    paper = PAPER['multistow']
    ax.plot([p[0] for p in paper], [p[3] for p in paper], '-', color='grey', alpha=0.5,
            marker='x', label='paper FOREST-J rollout')
    ax.plot([p[0] for p in paper], [p[2] for p in paper], '-', color='black', alpha=0.4,
            marker='x', label='paper CP+G')
    ax.set_xticks(steps, [f'{s}\n(n={r["count"]})' for s, r in zip(steps, ms['steps'])])
    ax.set_xlabel('step in chain')
    ax.set_ylabel('N-IoU')
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _representatives(rows: Sequence[Mapping], mode: str, limit: int) -> list[int]:
    picked: list[int] = []
    for key, buckets in (('size_bucket', SIZE_BUCKETS), ('difficulty', DIFFICULTY_BUCKETS)):
        for b in buckets:
            for i, r in enumerate(rows):
                if r['mode'] == mode and r[key] == b and i not in picked:
                    picked.append(i)
                    break
    return picked[:limit]


def _plot_qualitative(samples: Sequence[Sample], rows: Sequence[Mapping],
                      preds: Mapping[str, Mapping[str, np.ndarray]], mode: str,
                      path: Path, limit: int) -> bool:
    idx = _representatives(rows, mode, limit)
    if not idx:
        return False
    cols = ['pre RGB', 'pre masks + intent', 'new item', 'ground truth'] + \
        [LABELS.get(m, m) for m in ('cp_gravity', 'forest') if m in preds]
    fig, axes = subplots(len(idx), len(cols), figsize=(2.1 * len(cols), 2.2 * len(idx)),
                             squeeze=False)
    for r, i in enumerate(idx):
        s = samples[i]
        res = s.pre_rgb.shape[0]
        images = [s.pre_rgb, colorize_slots(s.pre_slots), colorize_slots(s.item[None]),
                  colorize_slots(s.post_slots)]
        images += [colorize_slots(preds[m][s.stow_id]) for m in ('cp_gravity', 'forest')
                   if m in preds]
        image_row(axes[r], images, cols if r == 0 else None, fontsize=9)
        boxes = [(s.intent[1:5], 'yellow')]
        if s.mode == 1:
            boxes.append((s.intent[5:9], 'cyan'))
        for (x1, y1, x2, y2), colour in boxes:
            axes[r][1].add_patch(Rectangle((x1 * res - 0.5, y1 * res - 0.5),
                                           (x2 - x1) * res, (y2 - y1) * res, fill=False,
                                           edgecolor=colour, lw=1.5))
        row = rows[i]
        scores = ', '.join(f'{LABELS.get(m, m)} {v:.2f}' for m, v in row['n_iou'].items()
                           if m != 'copy_paste')
        axes[r][0].set_ylabel(f'{row["size_bucket"]}, {row["difficulty"].replace("_", "-")}'
                              f'\nN-IoU {scores}', fontsize=7)
    fig.suptitle(f'{MODE_TITLES[mode]}: yellow = placement box, cyan = sweep box, '
                 'red = new item', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


def write_plots(out_dir: str | Path, metrics: Mapping, samples: Sequence[Sample],
                preds: Mapping[str, Mapping[str, np.ndarray]], *,
                qualitative_rows: int = 6) -> list[str]:
    """Write the PNG plots into out_dir; returns their paths."""
    out = Path(out_dir)
    methods = list(metrics['methods'])
    written = []
    path = out / 'niou_by_bucket.png'
    _plot_buckets(metrics['post_iou'], methods, path)
    written.append(str(path))
    swapped = [m for m in methods if m != 'copy_paste']
    if metrics.get('dlo'):
        path = out / 'dlo_regression.png'
        _plot_dlo(metrics['dlo'], swapped, path)
        written.append(str(path))
    ms = metrics.get('multistow')
    if ms and ms['steps']:
        path = out / 'multistow.png'
        _plot_multistow(ms, swapped, path)
        written.append(str(path))
    if metrics.get('reliability'):
        path = out / 'reliability.png'
        if _plot_reliability(metrics['reliability'], path):
            written.append(str(path))
    if metrics.get('ranking'):
        path = out / 'ranking.png'
        _plot_ranking(metrics['ranking'], path)
        written.append(str(path))
    for mode in MODE_NAMES:
        path = out / f'qualitative_{mode}.png'
        if _plot_qualitative(samples, metrics['per_event'], preds, mode, path,
                             qualitative_rows):
            written.append(str(path))
    return written
