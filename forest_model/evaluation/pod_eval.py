# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The pod protocol's workflow: load what the policies need, run the pods, write the report
(`forest plan-eval --pod`; the command-line module only parses and prints)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
import json
from pathlib import Path
import time

import numpy as np

from forest_model.dlo import DloPredictor
from forest_model.evaluation.pod import (
    PodConfig,
    PodPolicy,
    build_pod_policies,
    ranking_dataset,
    run_pods,
)
from forest_model.evaluation.pod_report import (
    plot_pod_bars,
    plot_pod_sequence,
    pod_metrics,
    write_pod_report,
)
from forest_model.evaluation.samples import finite_json
from forest_model.online.engine import ForesightEngine
from forest_model.online.pod_value import PodValueHead
from forest_model.planning import Objective, PlannerConfig
from forest_model.stage1.build import Stage1Config
from forest_model.world.model import WorldModel

__all__ = ['evaluate_pods', 'load_pod_policies']


def load_pod_policies(names: tuple[str, ...], checkpoint: str, dlo_path: str, steps: int,
                      samples: int, objective: Objective, induct_px_per_m: float,
                      value_path: str | None = None) -> dict[str, PodPolicy]:
    """Load the models the named policies need and build them (picklable via partial);
    ``induct_px_per_m`` describes the cell's induct camera to FOREST, as planner_node's and
    foresight_node's parameter does; ``value_path`` is the value head the objective 'value'
    ranks by."""
    dlo = DloPredictor.load(dlo_path) if {'dlo_cpg', 'forest'} & set(names) else None
    engine = None
    if 'forest' in names:
        model = WorldModel.load(checkpoint)
        engine = ForesightEngine(model, dlo, stage1=Stage1Config(
            resolution=model.resolution, induct_px_per_m=induct_px_per_m))
    head = PodValueHead.load(value_path) if value_path and objective.dlo == 'value' else None
    return build_pod_policies(names, engine=engine, dlo=dlo, steps=steps, samples=samples,
                              objective=objective, value_head=head)


def _example_pod(summaries: Sequence[Mapping], pair: Sequence[str]) -> int | None:
    """The pod where the pair's item counts differ most (ties: the lower index)."""
    by: dict[int, dict[str, int]] = {}
    for s in summaries:
        by.setdefault(s['pod'], {})[s['policy']] = s['items']
    scored = [(abs(v[pair[0]] - v[pair[1]]), -p) for p, v in by.items()
              if all(n in v for n in pair)]
    return -max(scored)[1] if scored else None


def evaluate_pods(cfg: PodConfig, names: tuple[str, ...], *, checkpoint: str, dlo_path: str,
                  planner: PlannerConfig, objective: Objective, out: Path, command: str,
                  workers: int = 1, progress: bool = True, value_path: str | None = None,
                  save_ranking: Path | None = None) -> dict:
    """Run every policy on the pods of ``cfg`` and write DIR/report.md, DIR/metrics.json,
    DIR/pod.png (the table's bars) and DIR/example_pod.png (one pod stow by stow under the
    best heuristic and FOREST); with ``save_ranking`` the forest policy's judged decisions as
    a value head's training data (npz: ranking_dataset). Returns the metrics."""
    t0 = time.perf_counter()
    make = partial(load_pod_policies, names, checkpoint, dlo_path, planner.steps,
                   planner.samples, objective, cfg.induct_px_per_m, value_path)
    stows, summaries, frames = run_pods(cfg, make, workers=workers, progress=progress)
    metrics = pod_metrics(stows, summaries)
    metrics['protocol'] = {
        'command': command, **cfg.__dict__, 'induct_px_per_m': cfg.induct_px_per_m,
        'policies': list(names), 'checkpoint': checkpoint, 'dlo': dlo_path,
        'forest': f'{planner.steps} steps x {planner.samples} samples, seed 0, every '
                  'candidate of every bin in one batched call (predict_pod), '
                  'planning.choose_pod',
        'objective': objective.to_dict(), 'workers': workers,
        'value_head': value_path if objective.dlo == 'value' else None}
    metrics['seconds'] = time.perf_counter() - t0
    metrics['cost'] = {p: e['seconds_per_pod'] for p, e in metrics['pod'].items()}
    out.mkdir(parents=True, exist_ok=True)
    plots = [str(plot_pod_bars(metrics, out / 'pod.png'))]
    best = metrics.get('best_heuristic')
    pair = [p for p in (best, 'forest') if p in names] or list(names[:2])
    example = _example_pod(summaries, pair) if len(pair) == 2 else None
    if example is not None:
        plots.append(str(plot_pod_sequence({p: frames[example][p] for p in pair}, example,
                                           out / 'example_pod.png')))
        metrics['example_pod'] = {'pod': example, 'policies': pair}
    if save_ranking is not None:
        data = ranking_dataset([s for s in stows if s.policy == 'forest'])
        np.savez_compressed(save_ranking, **data)
        metrics['ranking_data'] = {'path': str(save_ranking), 'rows': int(len(data['y'])),
                                   'states': int(len(np.unique(data['group'])))}
    metrics['pod_summaries'] = list(summaries)
    metrics['stows'] = [s.to_dict() for s in stows]
    (out / 'metrics.json').write_text(json.dumps(finite_json(metrics), indent=1))
    write_pod_report(out, metrics, plots)
    return metrics
