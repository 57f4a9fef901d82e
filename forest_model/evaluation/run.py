# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The evaluation workflow of `forest eval`: stage 1 on bags, the baselines and a checkpoint
scored at the product's and the paper's protocol, DLO, multi-stow, the report and the plots
(the command-line module only parses and prints)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
import json
from pathlib import Path
import time
from typing import Any

import numpy as np
import torch

from forest_model.checkpoints import default_dlo_path
from forest_model.dlo import DloPredictor
from forest_model.errors import ConfigError, InvalidInputError
from forest_model.evaluation.multistow import MODES, build_chains, run_multistow
from forest_model.evaluation.predictors import (
    Predictor,
    baseline_predictors,
    forest_predictor,
    placement_predictor,
)
from forest_model.evaluation.ranking import (
    ForestView,
    branched_states,
    has_branches,
    rank_methods,
    ranking_data,
    ranking_metrics,
    ranking_rows,
)
from forest_model.evaluation.report import write_plots, write_report
from forest_model.evaluation.runner import (
    Scored,
    dlo_table,
    headline,
    per_event_records,
    reliability,
    score_events,
)
from forest_model.evaluation.samples import finite_json, stage1_samples
from forest_model.online.engine import ForesightEngine
from forest_model.online.pod_value import PodValueHead
from forest_model.settings import default_of, override
from forest_model.stage1.build import Stage1Config, induct_px_per_m
from forest_model.stage1.canonical import INDUCT_THRESHOLD
from forest_model.world.model import WorldModel
from forest_model.world.sampling import PAPER_SAMPLING, SamplingConfig

__all__ = ['NODE_BASELINE', 'PRODUCT_SETTINGS', 'PROTOCOL_BASELINES', 'PROTOCOL_ITEMS',
           'EvalConfig', 'evaluate', 'product_sampling']

#: Copy-paste + gravity on the item read from the induct image (the node's item): the
#: baseline of the product protocol and what foresight_node's fallback publishes.
NODE_BASELINE = 'cp_gravity_node'
#: The new item each protocol scores (stage1.sample.ITEM_SOURCES) and its baseline method.
PROTOCOL_ITEMS = {'product': 'induct', 'paper': 'post'}
PROTOCOL_BASELINES = {'product': NODE_BASELINE, 'paper': 'cp_gravity'}
#: the sampling settings of the product protocol the command line sets (--seed: both).
PRODUCT_SETTINGS = ('steps', 'samples', 'direct_strength', 'sweep_strength', 'prior_decode',
                    'snap_iou', 'new_snap_iou')


@dataclass(frozen=True)
class EvalConfig:
    """What one evaluation scores, how, and where it writes."""

    bags: tuple[str, ...]
    out: Path
    #: FOREST world-model checkpoint; None: the baselines only.
    checkpoint: str | None = None
    #: the stage-1 sample cache; None: out/cache.
    cache: str | None = None
    #: 'both', 'product' or 'paper'.
    protocol: str = 'both'
    #: the paper protocol's sampling seed (the product's is in ``sampling``).
    seed: int = 0
    #: SamplingConfig settings of the product protocol (CHECKPOINT: the checkpoint's).
    sampling: Mapping[str, Any] = field(default_factory=dict)
    #: the induct camera (Stage1Config's; None: the default cell's).
    induct_px_per_m: float | None = None
    induct_threshold: float = INDUCT_THRESHOLD
    #: what of the induct station the new item is read from (Stage1Config.item_views).
    item_views: str = default_of(Stage1Config, 'item_views')
    #: a second test set from another world, scored into out/unseen with its induct scale
    #: (None: induct_px_per_m).
    unseen_bags: tuple[str, ...] = ()
    unseen_induct_px_per_m: float | None = None
    precision: str = 'auto'
    threads: int = 0
    device: str = 'cpu'
    max_events: int | None = None
    #: the DLO predictor; None: the shipped one when present.
    dlo: str | None = None
    use_dlo: bool = True
    multistow: bool = True
    qualitative: int = 6
    #: a value head (online.pod_value format) ranked beside FOREST's score ('forest_value')
    value_head: str | None = None
    #: write the value head's training data of the branched states here (NPZ)
    save_ranking: str | None = None


def product_sampling(model: WorldModel, values: Mapping[str, Any]) -> SamplingConfig:
    """The checkpoint's sampling config with the given settings."""
    try:
        return override(model.sampling, values)
    except ConfigError as exc:
        raise InvalidInputError(f'sampling: {exc}') from exc


def _dlo_path(cfg: EvalConfig) -> Path | None:
    if not cfg.use_dlo:
        return None
    if cfg.dlo:
        return Path(cfg.dlo)
    path = default_dlo_path()
    return path if path.is_file() else None


def _setup(cfg: EvalConfig) -> None:
    if cfg.threads < 0:
        raise InvalidInputError(f'--threads: expected >= 0, got {cfg.threads}')
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    if cfg.device == 'cuda' and not torch.cuda.is_available():
        raise InvalidInputError('--device: cuda requested but no CUDA device is available')
    Path(cfg.out).mkdir(parents=True, exist_ok=True)


@dataclass
class _Methods:
    """The predictors a run scores, those its multi-stow rollouts use, and what it records."""

    predictors: dict[str, Predictor]
    #: The multi-stow rollouts predict the same stow_ids again from predicted pre states: they
    #: get predictors of their own that record no confidence, so each event's confidence
    #: stays that of its single-stow prediction (the one its N-IoU scores).
    rollout: dict[str, Predictor] = field(default_factory=dict)
    protocols: dict[str, dict] = field(default_factory=dict)
    confidences: dict[str, dict[str, float]] = field(default_factory=dict)


def _methods(cfg: EvalConfig, model: WorldModel | None) -> _Methods:
    # The paper's protocol scores the paper's proxy for the item (the post-stow mask); the
    # product's scores the item read from the induct image as foresight_node reads it, beside
    # copy-paste + gravity on that same item (what the node's fallback answers with).
    got = _Methods(baseline_predictors('post'))
    got.predictors[NODE_BASELINE] = baseline_predictors('induct')['cp_gravity']
    if model is None:
        return got
    if model.placement is not None:       # what its diffusion starts from, on its own
        got.predictors['placement'] = placement_predictor(model.placement, item='induct')
    chosen = {'paper': ('forest_paper', PAPER_SAMPLING.with_(seed=cfg.seed)),
              'product': ('forest', product_sampling(model, cfg.sampling))}
    for name in (('paper', 'product') if cfg.protocol == 'both' else (cfg.protocol,)):
        method, sampling = chosen[name]
        item = PROTOCOL_ITEMS[name]
        got.confidences[method] = {}
        got.predictors[method] = forest_predictor(model, sampling, item=item,
                                                  as_node=name == 'product',
                                                  confidences=got.confidences[method])
        got.rollout[method] = forest_predictor(model, sampling, item=item,
                                               as_node=name == 'product')
        got.protocols[method] = {'protocol': name, 'sampling': sampling.to_dict(),
                                 'describe': sampling.describe(), 'item': item,
                                 'precision': model.precision.describe(),
                                 'baseline': PROTOCOL_BASELINES[name]}
    return got


def _dlo_rows(cfg: EvalConfig, metrics: dict, scored: Scored, swapped: list[str],
              resolution: int) -> None:
    dlo_path = _dlo_path(cfg)
    metrics['dlo'] = None
    if dlo_path is not None:
        dlo = DloPredictor.load(dlo_path)
        if dlo.resolution != resolution:
            raise InvalidInputError(f'--dlo: predictor resolution {dlo.resolution} != model '
                                    f'resolution {resolution}')
        metrics['dlo'] = dlo_table(dlo, scored, swapped)
    metrics['inputs']['dlo'] = str(dlo_path) if dlo_path else None


def _multistow(cfg: EvalConfig, scored: Scored, methods: _Methods,
               swapped: list[str]) -> dict | None:
    if not cfg.multistow:
        return None
    chains = build_chains(scored.samples, min_length=2)
    modes = {m: (MODES if m == 'forest' else ('teacher', 'rollout')) for m in swapped}
    return run_multistow(chains, {m: methods.rollout.get(m, methods.predictors[m])
                                  for m in swapped}, modes=modes, teacher=scored.preds)


def _ranking(cfg: EvalConfig, model: WorldModel | None, stage1: Stage1Config) -> dict | None:
    """Ranking of the alternatives of each branched state (None when the bags hold none)."""
    if not has_branches(cfg.bags):
        return None
    states, counts = branched_states(cfg.bags, induct_px_per_m=induct_px_per_m(stage1),
                                     induct_threshold=cfg.induct_threshold)
    dlo_path = _dlo_path(cfg)
    dlo = DloPredictor.load(dlo_path) if dlo_path is not None else None
    if (cfg.value_head or cfg.save_ranking) and model is None:
        raise InvalidInputError('--value-head/--save-ranking: need --checkpoint (the features '
                                "are FOREST's predictions)")
    view = None
    if model is not None:
        engine = ForesightEngine(model, dlo, device=cfg.device,
                                 stage1=replace(stage1, resolution=model.resolution))
        view = ForestView(engine, keep_features=bool(cfg.save_ranking))
    head = PodValueHead.load(cfg.value_head) if cfg.value_head else None
    methods = rank_methods(view=view, dlo=dlo, value_head=head)
    got = ranking_metrics(ranking_rows(states, methods))
    if cfg.save_ranking and view is not None and states:
        np.savez(cfg.save_ranking, **ranking_data(states, view))
    got['inputs'] = {**counts, 'methods': list(methods),
                     'forest': 'planner_node: 2 steps x 4 samples, geometric DLO + 0.02 x '
                               'confidence (forest_learned: its learned DLO instead)',
                     'value_head': cfg.value_head, 'saved': cfg.save_ranking}
    return got


def evaluate(cfg: EvalConfig) -> dict:
    """Run the whole evaluation; returns the metrics dict (also written to cfg.out)."""
    t0 = time.perf_counter()
    _setup(cfg)
    out = Path(cfg.out)
    model = (WorldModel.load(cfg.checkpoint, device=cfg.device, precision=cfg.precision)
             if cfg.checkpoint else None)
    methods = _methods(cfg, model)
    resolution = model.resolution if model is not None else 64
    cache_dir = Path(cfg.cache) if cfg.cache else out / 'cache'
    stage1 = Stage1Config(resolution=resolution, induct_px_per_m=cfg.induct_px_per_m,
                          induct_threshold=cfg.induct_threshold, item_views=cfg.item_views)
    chosen = stage1_samples(list(cfg.bags), cache_dir, stage1,
                            max_slots=None if model is None else model.max_slots,
                            max_events=cfg.max_events)
    scored = score_events(chosen.samples, methods.predictors)
    names = list(methods.predictors)
    metrics: dict = {
        'inputs': {
            'bags': [str(b) for b in cfg.bags], 'cache': str(cache_dir),
            'stage1_events': chosen.summary.events, 'stage1_kept': chosen.summary.kept,
            'events': len(scored.samples),
            'direct_insert': sum(s.mode == 0 for s in scored.samples),
            'sweep_insert': sum(s.mode == 1 for s in scored.samples),
            'skipped_failed_stows': chosen.failed,
            'skipped_too_many_slots': chosen.too_many_slots,
            'checkpoint': cfg.checkpoint, 'model': model.name if model else None,
            'protocols': methods.protocols,
        },
        'methods': names,
        'post_iou': scored.table(),
        'headline': headline(scored, methods.protocols),
        'reliability': {m: reliability(scored, m, conf)
                        for m, conf in methods.confidences.items()},
    }
    swapped = [m for m in names if m != 'copy_paste']
    _dlo_rows(cfg, metrics, scored, swapped, resolution)
    metrics['multistow'] = _multistow(cfg, scored, methods, swapped)
    metrics['per_event'] = per_event_records(scored)
    for row in metrics['per_event']:
        row['confidence'] = {m: c.get(row['stow_id']) for m, c in methods.confidences.items()}
    ranked = _ranking(cfg, model, stage1)
    if ranked is not None:
        metrics['ranking'] = ranked.pop('ranking')
        metrics['ranking_detail'] = ranked
    if cfg.unseen_bags:
        metrics['unseen'] = _evaluate_unseen(cfg)
    metrics['inputs']['seconds'] = time.perf_counter() - t0
    plots = write_plots(out, metrics, scored.samples, scored.preds,
                        qualitative_rows=cfg.qualitative)
    metrics['inputs']['seconds'] = time.perf_counter() - t0
    metrics['plots'] = plots
    (out / 'metrics.json').write_text(json.dumps(finite_json(metrics), indent=1))
    write_report(out, metrics, plots)
    return metrics


def _evaluate_unseen(cfg: EvalConfig) -> dict:
    """The same evaluation on cfg.unseen_bags into out/unseen; its headline for the report."""
    px = cfg.unseen_induct_px_per_m
    sub = replace(cfg, bags=cfg.unseen_bags, out=Path(cfg.out) / 'unseen', cache=None,
                  unseen_bags=(), induct_px_per_m=cfg.induct_px_per_m if px is None else px)
    got = evaluate(sub)
    return {'bags': got['inputs']['bags'], 'events': got['inputs']['events'],
            'induct_px_per_m': sub.induct_px_per_m, 'report': 'unseen/report.md',
            'stage1_events': got['inputs']['stage1_events'],
            'stage1_kept': got['inputs']['stage1_kept'], 'post_iou': got['post_iou'],
            'headline': got['headline']}
