# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The workflow of `forest plan-eval`: the single-bin protocol's bins filled stow by stow
under each policy, or the pod protocol's pods (evaluation/pod_eval.py), and their report
(the command-line module only parses and prints)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
import json
from pathlib import Path
import time

import torch

from forest_model.dlo import DloPredictor
from forest_model.evaluation.closed_loop import (
    ClosedLoopConfig,
    Policy,
    StowRecord,
    build_policies,
    run_closed_loop,
)
from forest_model.evaluation.closed_loop_report import (
    closed_loop_metrics,
    example_bin,
    plot_bin_sequence,
    plot_closed_loop,
    write_closed_loop_report,
)
from forest_model.evaluation.pod import PodConfig
from forest_model.evaluation.pod_eval import evaluate_pods
from forest_model.evaluation.samples import finite_json
from forest_model.online.engine import ForesightEngine
from forest_model.planning import Objective, PlannerConfig
from forest_model.sim.family import family
from forest_model.stage1.build import Stage1Config
from forest_model.world.model import WorldModel

__all__ = ['PlanEvalConfig', 'evaluate_plan', 'load_policies']


@dataclass(frozen=True)
class PlanEvalConfig:
    """One `forest plan-eval` run: the protocol's bins or pods, the policies and their
    models, and where it writes."""

    #: the single-bin protocol's bins (ClosedLoopConfig) or the pod protocol's (PodConfig)
    protocol: ClosedLoopConfig | PodConfig
    policies: tuple[str, ...]
    out: Path
    #: the FOREST world-model checkpoint and the DLO predictor the policies load
    checkpoint: str
    dlo: str
    #: the planner's sampling and candidates, and the forest (pod: and CP+G) policies' choice
    planner: PlannerConfig
    objective: Objective
    workers: int = 1
    #: torch CPU threads
    threads: int = 1
    progress: bool = True
    #: the pod protocol's: the value head the objective 'value' ranks by, and where the
    #: forest policy's judged decisions are written (None: not written)
    value_head: str | None = None
    save_ranking: Path | None = None
    #: the command line recorded in metrics.json
    command: str = 'forest plan-eval (called in process)'


def load_policies(names: tuple[str, ...], checkpoint: str, dlo_path: str, steps: int,
                  samples: int, objective: Objective, induct_px_per_m: float | None = None
                  ) -> dict[str, Policy]:
    """Load the models the named policies need and build them (picklable via partial);
    ``induct_px_per_m`` describes the world's induct camera to FOREST, as a cell's node
    parameter does."""
    needs_model = any(n.startswith('forest') for n in names)
    dlo = DloPredictor.load(dlo_path) if ('dlo_cpg' in names or needs_model) else None
    engine = None
    if needs_model:
        model = WorldModel.load(checkpoint)
        engine = ForesightEngine(model, dlo, stage1=Stage1Config(
            resolution=model.resolution, induct_px_per_m=induct_px_per_m))
    return build_policies(names, engine=engine, dlo=dlo, steps=steps, samples=samples,
                          objective=objective)


def evaluate_plan(cfg: PlanEvalConfig) -> dict:
    """Run every policy on the bins (or pods) of ``cfg.protocol`` and write DIR/report.md,
    DIR/metrics.json and the plots; returns the metrics."""
    cfg.protocol.validate()
    torch.set_num_threads(cfg.threads)
    if isinstance(cfg.protocol, PodConfig):
        return evaluate_pods(cfg.protocol, cfg.policies, checkpoint=cfg.checkpoint,
                             dlo_path=cfg.dlo, planner=cfg.planner, objective=cfg.objective,
                             out=cfg.out, command=cfg.command, workers=cfg.workers,
                             progress=cfg.progress, value_path=cfg.value_head,
                             save_ranking=cfg.save_ranking)
    return _fill_bins(cfg, cfg.protocol)


def _fill_bins(cfg: PlanEvalConfig, bins: ClosedLoopConfig) -> dict:
    t0 = time.perf_counter()
    planner = cfg.planner
    make = partial(load_policies, cfg.policies, cfg.checkpoint, cfg.dlo, planner.steps,
                   planner.samples, cfg.objective, family(bins.family).induct_px_per_m)
    records, summaries = run_closed_loop(bins, make, workers=cfg.workers,
                                         progress=cfg.progress, keep_snapshots=True)
    metrics = closed_loop_metrics(records, summaries)
    metrics['protocol'] = {
        'command': cfg.command,
        **{k: v for k, v in bins.__dict__.items() if k != 'physics'},
        'policies': list(cfg.policies), 'checkpoint': cfg.checkpoint, 'dlo': cfg.dlo,
        'forest': f'{planner.steps} steps x {planner.samples} samples, seed 0, K candidates '
                  'in one batched call, planning.choose',
        'objective': cfg.objective.to_dict(),
        'workers': cfg.workers}
    metrics['seconds'] = time.perf_counter() - t0
    _write_bins(cfg, bins, metrics, records, summaries)
    return metrics


def _write_bins(cfg: PlanEvalConfig, bins: ClosedLoopConfig, metrics: dict,
                records: list[StowRecord], summaries: list[dict]) -> None:
    """DIR/closed_loop.png, DIR/example_bin.png (one bin stow by stow under the heuristic
    and FOREST), DIR/metrics.json (with every stow) and DIR/report.md."""
    out, names = cfg.out, cfg.policies
    out.mkdir(parents=True, exist_ok=True)
    plots = [str(plot_closed_loop(metrics, out / 'closed_loop.png'))]
    pair = [p for p in ('heuristic', 'forest') if p in names] or list(names[:2])
    example = example_bin(records, pair)
    if example is not None:
        plots.append(str(plot_bin_sequence(records, bins, example, pair,
                                           out / 'example_bin.png')))
        metrics['example_bin'] = {'bin_index': example, 'policies': pair}
    for r in records:
        r.snapshot = None
    metrics['bin_summaries'] = summaries
    metrics['stows'] = [r.to_dict() for r in records]
    (out / 'metrics.json').write_text(json.dumps(finite_json(metrics), indent=1))
    write_closed_loop_report(out, metrics, plots)
