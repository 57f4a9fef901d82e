# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The paper's tables written: README.md (tables beside the paper's numbers, the claims),
metrics.json and the appendix figures, from paper_tables.compute's result."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import json
from pathlib import Path

import numpy as np

from forest_model.evaluation.metrics import (
    DIFFICULTY_BUCKETS,
    DIFFICULTY_THRESHOLDS,
    MODE_NAMES,
    SIZE_BUCKETS,
)
from forest_model.evaluation.paper_tables import LABELS, PAPER_EXTRA, SHIPPED, Rollouts
from forest_model.evaluation.render import cell, colorize_slots, image_row, subplots
from forest_model.evaluation.report import PAPER
from forest_model.evaluation.runner import Scored
from forest_model.evaluation.samples import finite_json
from forest_model.stage1.sample import Sample

__all__ = ['plot_histograms', 'plot_multistep', 'tables_md', 'write']

_PAPER_ABLATION = {'J': 'FOREST-DI', 'J-noRGB': 'DI w/o RGB', 'J-noProp': 'DI w/o Prop',
                   'J-noRGB-noProp': 'DI w/o RGB + Prop'}
_ROWS = (('n_iou', 'N-IoU'), ('o_iou', 'O-IoU'), *((b, f'N-IoU {b}') for b in SIZE_BUCKETS),
         *((b, f'N-IoU {b.replace("_", "-")}') for b in DIFFICULTY_BUCKETS))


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
                cells.append(cell(v, 3))
            cells += [cell(get(mode).get(key) if get(mode) else None, 3) for _, get in paper_cols]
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
             '(2k) = trained by `forest pipeline --recipe ablations` (recipe cpu-ablation: '
             "the cpu recipe at 2000 world steps, the shipped mask VAE); 'J shipped (8k)' is "
             'forest_cpu_j.pt (recipe cpu, 8000 steps). '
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
                         f'{cell(entry["methods"][m]["n_iou"], 3)} | '
                         f'{cell(entry["methods"][m]["o_iou"], 3)} | '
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
        lines.append(f'| {mode.replace("_", " ")} | GT | {cell(entry["mae"]["gt"])} | - | - | - '
                     f'| - | - | {cell(pm.get("gt"))} | - |')
        base = entry['increase_over_gt'].get('cp_gravity')
        for c in [c for c in cols if c in entry['mae']]:
            inc = entry['increase_over_gt'][c]
            cut = None if c == 'cp_gravity' or base is None or base < 1e-4 else 1 - inc / base
            fit = entry['fit'][c]
            p = pm.get(paper_key.get(c, ''))
            lines.append(
                f'| {mode.replace("_", " ")} | {_col(c)} | {cell(entry["mae"][c])} | '
                f'{cell(inc)} | '
                f'{"-" if cut is None else f"{cut:.0%}"} | {cell(fit["slope"], 3)} | '
                f'{cell(fit["intercept"], 4)} | {cell(fit["r2"], 3)} | {cell(p)} | '
                f'{cell(None if p is None else p - pm["gt"])} |')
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
        cells = [cell(r[m][k], 3) for m, k in series]
        p = paper.get(r['step'])
        q = PAPER_EXTRA['multistow_disi'].get(r['step'])
        extra = [cell(p[2], 3) if p else '-', cell(q[0], 3) if q else '-',
                 cell(q[1], 3) if q else '-', cell(p[3], 3) if p else '-',
                 cell(p[4], 3) if p else '-']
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
        fig, axes = subplots(1, 2, figsize=(9, 3.2), squeeze=False)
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
    fig, axes = subplots(len(rows), len(cols), figsize=(2.0 * len(cols), 2.0 * len(rows)),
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
