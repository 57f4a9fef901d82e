# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest adapt`: a cell's recordings -> a model for that cell, and whether to switch to it.

What docs/cell.md's "Adapting to your cell" steps do, as one command:

1. stage 1 on the recordings with the cell's induct camera (one cache);
2. a held-out test split of whole bins (``test_fraction`` of the stows; a stow's post state
   is the next one's pre state, so bins are never split), the rest the training cache;
3. `forest train --recipe adapt --init START` for the placement prior, the world model (the
   recipe keeps the EMA weights of the best held-out N-IoU on its own validation bins, the
   start's included: train/recipes.py ``keep_best``) and the DLO predictor, each the command
   a person would type;
4. the start, the adapted model and copy-paste + gravity on the test split at the product
   protocol (the node's item and sampling, each stow predicted alone), per mode with paired
   95 % intervals over bins, and the verdict (``decide``).

It writes OUT/world_adapted.pt and OUT/dlo_adapted.pt (what training made), OUT/world.pt
and OUT/dlo.pt (what to serve: the adapted files on the verdict switch, copies of the start
files on keep, so the file foresight_node loads never loses to its start on the held-out
bins), OUT/adapt.json and OUT/report.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import json
from pathlib import Path
import shutil
import sys

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.evaluation.metrics import paired_bootstrap
from forest_model.evaluation.predictors import baseline_predictors, forest_predictor
from forest_model.evaluation.runner import score_events
from forest_model.evaluation.samples import finite_json
from forest_model.settings import default_of
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.cache import SampleCache, write_subset
from forest_model.stage1.canonical import INDUCT_THRESHOLD
from forest_model.stage1.dataset import build_dataset
from forest_model.train.pipeline import Step, run_plan
from forest_model.train.recipes import recipe
from forest_model.world.checkpoint import FORMAT_WORLD, load_checkpoint
from forest_model.world.model import WorldModel

__all__ = ['MODES', 'AdaptConfig', 'Split', 'adapt_cell', 'compare', 'decide', 'plan_adapt',
           'scaled_steps', 'split_bins', 'write_report']

MODES = ('direct_insert', 'sweep_insert')


@dataclass(frozen=True)
class Split:
    """Indexes into a cache: training and held-out test stows (whole bins)."""

    train: tuple[int, ...]
    test: tuple[int, ...]


def split_bins(bin_ids: Sequence[str], test_fraction: float, seed: int) -> Split:
    """Whole bins, drawn in a seeded random order, go to the test split until it holds
    ``test_fraction`` of the stows (at least one bin, never all)."""
    if not 0.0 < test_fraction < 1.0:
        raise InvalidInputError(f'--test-fraction: must be in (0, 1), got {test_fraction}')
    bins: dict[str, list[int]] = {}
    for i, b in enumerate(bin_ids):
        bins.setdefault(str(b), []).append(i)
    if len(bins) < 2:
        raise InvalidInputError(f'recordings: {len(bins)} bin(s); a held-out split needs '
                                'stows of at least two bins')
    names = sorted(bins)
    target = test_fraction * len(bin_ids)
    test: list[int] = []
    for k in np.random.default_rng(seed).permutation(len(names)):
        if test and len(test) >= target:
            break
        if len(test) + len(bins[names[k]]) >= len(bin_ids):
            continue
        test += bins[names[k]]
    chosen = set(test)
    return Split(tuple(i for i in range(len(bin_ids)) if i not in chosen), tuple(sorted(test)))


#: steps scaled to the data: at most this many passes over the training stows per stage (the
#: recipe's steps are the cap), at least MIN_STEPS steps.
MAX_EPOCHS = 100
MIN_STEPS = 50
#: held-out evaluations of the world stage (keep_best chooses among them and the start).
EVALUATIONS = 6


def scaled_steps(recipe_steps: int, batch_size: int, n_train: int) -> int:
    """A stage's optimizer steps for n_train stows: MAX_EPOCHS passes over them, within
    [MIN_STEPS, the recipe's steps]."""
    return int(min(recipe_steps, max(MIN_STEPS, -(-MAX_EPOCHS * n_train // batch_size))))


def plan_adapt(out: Path, train_cache: Path, start: Path, dlo_start: Path | None,
               n_train: int, *, stages: Sequence[str] = ('placement', 'world', 'dlo'),
               world_args: Sequence[str] = (), progress: bool = True) -> list[Step]:
    """The `forest train --recipe adapt` commands of the stages, in order, each at
    scaled_steps of the recipe's steps for n_train stows."""
    rec = recipe('adapt')
    forest = str(Path(sys.executable).with_name('forest'))
    common = ('--recipe', 'adapt', '--cache', str(train_cache),
              *(() if progress else ('--no-progress',)))

    def iters(stage) -> tuple[str, str]:
        return '--iters', str(scaled_steps(stage.iters, stage.batch_size, n_train))
    world_iters = scaled_steps(rec.world.iters, rec.world.batch_size, n_train)
    steps = []
    placement = out / 'placement.pt'
    if 'placement' in stages:
        steps.append(Step('placement', ((forest, 'train', '--stage', 'placement', *common,
                                         *iters(rec.placement), '--init', str(start),
                                         '--out', str(placement)),)))
    if 'world' in stages:
        prior = ('--placement', str(placement)) if 'placement' in stages else ()
        steps.append(Step('world', ((
            forest, 'train', '--stage', 'world', *common, '--iters', str(world_iters),
            '--eval-every', str(max(1, world_iters // EVALUATIONS)), '--init', str(start),
            *prior, '--out', str(out / 'world_full.pt'), '--export',
            str(out / 'world_adapted.pt'),
            *world_args),)))
    if 'dlo' in stages and dlo_start is not None:
        steps.append(Step('dlo', ((forest, 'train', '--stage', 'dlo', *common,
                                   *iters(rec.dlo), '--init', str(dlo_start),
                                   '--out', str(out / 'dlo_adapted.pt')),)))
    return steps


def stage1(recordings: Sequence[str], cache: Path, config: Stage1Config, *,
           progress: bool = True) -> SampleCache:
    """Stage 1 on the recordings into the cache directory (reused when its inputs match)."""
    build_dataset(recordings, cache, config, progress=progress)
    return SampleCache(cache)


def write_splits(cache: SampleCache, out: Path, split: Split) -> tuple[SampleCache, SampleCache]:
    return (write_subset(cache, out / 'train_cache', split.train, note='forest adapt: train'),
            write_subset(cache, out / 'test_cache', split.test, note='forest adapt: test'))


def compare(test: SampleCache, models: dict[str, WorldModel], *, progress: bool = True
            ) -> dict:
    """Each model (at its own sampling, the node's item, each stow alone) and CP+G on the
    node's item, on the test split's successful stows that fit every model: per mode the
    mean N-IoU and O-IoU, and paired differences over bins."""
    max_slots = min(m.max_slots for m in models.values())
    samples = [s for s in test if s.success and s.n_slots <= max_slots]
    if not samples:
        raise InvalidInputError('test split: no successful stow the models can take')
    predictors = {name: forest_predictor(m, item='induct', as_node=True)
                  for name, m in models.items()}
    predictors['cp_gravity'] = baseline_predictors('induct')['cp_gravity']
    scored = score_events(samples, predictors, progress=progress)
    names = list(predictors)
    out: dict = {'stows': len(scored.samples), 'modes': {}}
    pairs = [(a, b) for a in names for b in names if a != b and (a, b) in (
        ('adapted', 'start'), ('adapted', 'cp_gravity'), ('start', 'cp_gravity'))]
    for mode in MODES + ('all',):
        idx = [i for i, s in enumerate(scored.samples)
               if mode == 'all' or MODES[s.mode] == mode]
        if not idx:
            continue
        bins = [scored.samples[i].bin_id for i in idx]
        n = {k: [scored.scores[k]['n_iou'][i] for i in idx] for k in names}
        o = {k: [scored.scores[k]['o_iou'][i] for i in idx] for k in names}
        out['modes'][mode] = {
            'count': len(idx),
            'n_iou': {k: float(np.mean(v)) for k, v in n.items()},
            'o_iou': {k: float(np.nanmean(v)) if np.isfinite(v).any() else None
                      for k, v in o.items()},
            'difference': {f'{a} - {b}': paired_bootstrap(n[a], n[b], bins)
                           for a, b in pairs}}
    return out


def decide(comparison: dict, kept_start: bool) -> tuple[str, str]:
    """('switch' | 'keep', why) from the test split, stated before any run: switch when the
    adapted model's N-IoU over all test stows beats the start's with the paired interval
    above 0 and no mode's mean is below the start's; keep otherwise (also when the recipe
    kept the start's weights)."""
    if kept_start:
        return 'keep', ('no training step beat the start on the validation bins, so the '
                        "adapted world file is the start's model")
    all_ = comparison['modes'].get('all')
    if all_ is None or 'adapted - start' not in all_['difference']:
        return 'keep', 'no comparison of adapted and start on the test split'
    d = all_['difference']['adapted - start']
    worse = [m for m in MODES if m in comparison['modes']
             and comparison['modes'][m]['difference']['adapted - start']['mean'] < 0]
    if d['lo'] > 0 and not worse:
        return 'switch', (f'adapted - start N-IoU {d["mean"]:+.3f} [{d["lo"]:+.3f}, '
                          f'{d["hi"]:+.3f}] over {all_["count"]} held-out stows, no mode worse')
    if worse:
        return 'keep', f'the adapted model is worse than the start on {", ".join(worse)}'
    return 'keep', (f'adapted - start N-IoU {d["mean"]:+.3f} [{d["lo"]:+.3f}, {d["hi"]:+.3f}]:'
                    ' not shown better on the held-out stows')


def write_report(path: Path, result: dict) -> None:
    """report.md of a forest adapt run (result: adapt.json's content)."""
    c = result['comparison']
    lines = ['# forest adapt', '',
             f'- recordings: {", ".join(result["recordings"])}',
             f'- stage 1: {result["stage1"]["kept"]} usable stows of '
             f'{result["stage1"]["events"]} events; induct camera '
             + (f'{px} px/m' if (px := result['stage1']['induct_px_per_m']) else
                "the simulator's scale"),
             f'- split by bin (seed {result["seed"]}): {result["train_stows"]} training stows '
             f'(of which the world stage holds out its own validation bins), '
             f'{result["test_stows"]} test stows',
             f'- start: {result["start"]}; adapted: {result["adapted"]} (world weights of '
             f'step {result["kept_step"]}; 0 = the start\'s)',
             f'- protocol: product (the item read from the induct image, each stow predicted '
             f'alone at the model\'s sampling: {result["sampling"]})', '',
             f'**Verdict: {result["verdict"]}** — {result["why"]}. `{result["serve"]}` is '
             f'{result["serve_is"]}.', '',
             '| mode | stows | N-IoU start | N-IoU adapted | N-IoU CP+G | adapted - start '
             '[95 %] | adapted - CP+G [95 %] |', '|---|---|---|---|---|---|---|']
    for mode, m in c['modes'].items():
        n, d = m['n_iou'], m['difference']
        lines.append(f'| {mode} | {m["count"]} | {n.get("start", float("nan")):.3f} | '
                     f'{n.get("adapted", float("nan")):.3f} | {n["cp_gravity"]:.3f} | '
                     f'{_cell(d, "adapted - start")} | {_cell(d, "adapted - cp_gravity")} |')
    lines += ['', f'Training curves: {", ".join(result["curves"]) or "none"}.', '',
              'Serve it: `ros2 run forest_ros foresight_node --ros-args -p model_path:='
              f'{result["serve"]}' + (f' -p dlo_model_path:={result["dlo"]}'
                                        if result.get('dlo') else '')
              + (f' -p induct_px_per_m:={px}' if px else '') + '`', '']
    path.write_text('\n'.join(lines))


def _cell(differences: dict, key: str) -> str:
    if key not in differences:
        return '-'
    v = differences[key]
    return f'{v["mean"]:+.3f} [{v["lo"]:+.3f}, {v["hi"]:+.3f}]'


@dataclass(frozen=True)
class AdaptConfig:
    """One `forest adapt` run: the cell's recordings, the start files and where it writes."""

    recordings: tuple[str, ...]
    out: Path
    #: the world model to start from
    init: str
    #: the DLO predictor to start from; None: no DLO stage
    dlo_init: str | None = None
    induct_px_per_m: float | None = None
    induct_threshold: float = INDUCT_THRESHOLD
    #: what of the induct station the new item is read from (Stage1Config.item_views)
    item_views: str = default_of(Stage1Config, 'item_views')
    #: stage 1's cache of the recordings; None: out/cache
    cache: str | None = None
    #: share of the stows (whole bins) held out for the verdict, and the split's seed
    test_fraction: float = 0.2
    seed: int = 0
    #: train on the first max_stows training stows only (an adaptation curve)
    max_stows: int | None = None
    #: comma-separated, of placement, world, dlo (world among them)
    stages: str = 'placement,world,dlo'
    #: more `forest train --stage world` options
    world_args: tuple[str, ...] = ()
    progress: bool = True


def _splits(cfg: AdaptConfig, start: WorldModel) -> tuple[SampleCache, SampleCache,
                                                          SampleCache]:
    """Stage 1 on the recordings, then its training and test caches (whole bins)."""
    config = Stage1Config(resolution=start.resolution, induct_px_per_m=cfg.induct_px_per_m,
                          induct_threshold=cfg.induct_threshold, item_views=cfg.item_views)
    cache = stage1(list(cfg.recordings), Path(cfg.cache) if cfg.cache else cfg.out / 'cache',
                   config, progress=cfg.progress)
    if len(cache) == 0:
        raise InvalidInputError(f'recordings: stage 1 kept no stow of {list(cfg.recordings)}')
    split = split_bins([s.bin_id for s in cache], cfg.test_fraction, cfg.seed)
    train_idx = split.train
    if cfg.max_stows is not None:
        if cfg.max_stows < 1:
            raise InvalidInputError(f'--max-stows: expected >= 1, got {cfg.max_stows}')
        train_idx = train_idx[:cfg.max_stows]
    train, test = write_splits(cache, cfg.out, Split(train_idx, split.test))
    print(f'forest adapt: {len(cache)} usable stows; {len(train)} to train on, {len(test)} '
          f"held out ({cfg.test_fraction:g} of the bins' stows, seed {cfg.seed})",
          flush=True)
    return cache, train, test


def _train(cfg: AdaptConfig, n_train: int) -> list[str]:
    """The stages' `forest train` commands, each printed and run; returns the stages."""
    stages = [s for s in cfg.stages.split(',') if s]
    unknown = sorted(set(stages) - {'placement', 'world', 'dlo'})
    if unknown or 'world' not in stages:
        raise InvalidInputError(f'--stages: some of placement, world, dlo with world, got '
                                f'{cfg.stages!r}')
    steps = plan_adapt(cfg.out, cfg.out / 'train_cache', Path(cfg.init),
                       None if cfg.dlo_init is None else Path(cfg.dlo_init), n_train,
                       stages=stages, world_args=cfg.world_args, progress=cfg.progress)
    for step in steps:
        for cmd in step.commands:
            print(f'[{step.stage}] {" ".join(cmd)}', flush=True)
    run_plan(steps, progress=cfg.progress)
    return stages


def _serve(cfg: AdaptConfig, switch: bool, stages: Sequence[str]) -> bool:
    """out/world.pt (and out/dlo.pt after a DLO stage): the adapted files on switch, copies
    of the start's otherwise; returns whether out/dlo.pt is served."""
    serve = {'world.pt': cfg.out / 'world_adapted.pt' if switch else Path(cfg.init)}
    if cfg.dlo_init is not None and 'dlo' in stages:
        serve['dlo.pt'] = cfg.out / 'dlo_adapted.pt' if switch else Path(cfg.dlo_init)
    for name, src in serve.items():
        shutil.copyfile(src, cfg.out / name)
    return 'dlo.pt' in serve


def adapt_cell(cfg: AdaptConfig) -> dict:
    """Adapt the start model to the cell's recordings, judge it on the held-out bins and
    write what to serve, adapt.json and report.md; returns adapt.json's content."""
    out = cfg.out
    out.mkdir(parents=True, exist_ok=True)
    start = WorldModel.load(cfg.init)
    cache, train, test = _splits(cfg, start)
    stages = _train(cfg, len(train))
    adapted = WorldModel.load(out / 'world_adapted.pt')
    kept_step = int(load_checkpoint(out / 'world_full.pt', FORMAT_WORLD)
                    .get('history', {}).get('kept_step', -1))
    comparison = compare(test, {'start': start, 'adapted': adapted}, progress=cfg.progress)
    verdict, why = decide(comparison, kept_start=kept_step == 0)
    switch = verdict == 'switch'
    with_dlo = _serve(cfg, switch, stages)
    counts = cache.index['counts']
    result = {'recordings': list(cfg.recordings), 'out': str(out), 'start': cfg.init,
              'adapted': str(out / 'world_adapted.pt'), 'serve': str(out / 'world.pt'),
              'serve_is': 'the adapted model' if switch else 'the start',
              'dlo': str(out / 'dlo.pt') if with_dlo else None,
              'seed': cfg.seed, 'train_stows': len(train), 'test_stows': len(test),
              'kept_step': kept_step, 'sampling': adapted.sampling.describe(),
              'stage1': {'events': int(counts['events']), 'kept': int(counts['kept']),
                         'induct_px_per_m': cfg.induct_px_per_m},
              'comparison': comparison, 'verdict': verdict, 'why': why,
              'curves': [str(p) for p in (out / 'world_full.png', out / 'placement.png')
                         if p.is_file()]}
    (out / 'adapt.json').write_text(json.dumps(finite_json(result), indent=1))
    write_report(out / 'report.md', result)
    return result
