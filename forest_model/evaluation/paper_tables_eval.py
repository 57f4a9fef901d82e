# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The workflow of `forest paper-tables`: the shipped FOREST-J and the variants found loaded,
stage 1 on the bags, the tables and claims computed (evaluation/paper_tables.py) and written
(evaluation/paper_tables_report.py); the command-line module only parses and prints."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
import time

import torch

from forest_model.dlo import DloPredictor
from forest_model.errors import InvalidInputError
from forest_model.evaluation.paper_tables import SHIPPED, VARIANTS, compute, variant_file
from forest_model.evaluation.paper_tables_report import write
from forest_model.evaluation.samples import stage1_samples
from forest_model.settings import default_of
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.canonical import INDUCT_THRESHOLD
from forest_model.world.model import WorldModel
from forest_model.world.sampling import PAPER_SAMPLING

__all__ = ['PaperTables', 'PaperTablesConfig', 'paper_tables']


@dataclass(frozen=True)
class PaperTablesConfig:
    """What `forest paper-tables` scores, at which protocols, and where it writes."""

    bags: tuple[str, ...]
    out: Path
    #: the shipped FOREST-J
    checkpoint: str
    #: the --work directory of `forest pipeline --recipe ablations`; None: no variants
    variants: str | None = None
    #: the DLO predictor; None: no DLO table
    dlo: str | None = None
    #: 'both', 'paper' or 'product'
    protocol: str = 'both'
    seed: int = 0
    #: the stage-1 cache; None: out/cache
    cache: str | None = None
    multistow: bool = True
    max_events: int | None = None
    #: bootstrap resamples of the claims
    resamples: int = 2000
    #: torch CPU threads (0: torch's own choice)
    threads: int = 0
    induct_px_per_m: float | None = None
    induct_threshold: float = INDUCT_THRESHOLD
    #: what of the induct station the new item is read from (Stage1Config.item_views)
    item_views: str = default_of(Stage1Config, 'item_views')
    #: the command line recorded in metrics.json
    command: str = 'forest paper-tables'


@dataclass(frozen=True)
class PaperTables:
    """What one run made: each protocol's judged claims, the files written, its seconds."""

    claims: Mapping[str, list[dict]]
    files: list[str]
    seconds: float


def _load_models(cfg: PaperTablesConfig) -> dict[str, WorldModel]:
    """The shipped FOREST-J and the variants found in cfg.variants (a note names those
    missing: their columns stay empty)."""
    models = {SHIPPED: WorldModel.load(cfg.checkpoint)}
    missing = []
    if cfg.variants:
        for name in VARIANTS:
            path = variant_file(Path(cfg.variants), name)
            if path is not None:
                models[name] = WorldModel.load(path)
            else:
                missing.append(name)
    if missing:
        print(f'paper-tables: no checkpoint for {", ".join(missing)} in {cfg.variants} '
              '(`forest pipeline --recipe ablations --stages data,world` trains them); their '
              'columns stay empty')
    resolutions = {m.resolution for m in models.values()}
    if len(resolutions) != 1:
        raise InvalidInputError(f'paper-tables: the checkpoints differ in resolution '
                                f'{sorted(resolutions)}')
    return models


def paper_tables(cfg: PaperTablesConfig) -> PaperTables:
    """Score every model and baseline on the bags' stows and write cfg.out's README.md (the
    tables, the claims), metrics.json and the figures."""
    t0 = time.perf_counter()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    models = _load_models(cfg)
    stage1 = Stage1Config(resolution=models[SHIPPED].resolution,
                          induct_px_per_m=cfg.induct_px_per_m,
                          induct_threshold=cfg.induct_threshold, item_views=cfg.item_views)
    samples = stage1_samples(
        list(cfg.bags), Path(cfg.cache) if cfg.cache else cfg.out / 'cache', stage1,
        max_slots=min(m.max_slots for m in models.values()),
        max_events=cfg.max_events).samples
    protocols = ('paper', 'product') if cfg.protocol == 'both' else (cfg.protocol,)
    dlo = DloPredictor.load(cfg.dlo) if cfg.dlo else None
    out = compute(samples, models, protocols=protocols, seed=cfg.seed, dlo=dlo,
                  multistow=cfg.multistow, resamples=cfg.resamples)
    settings = {p: (PAPER_SAMPLING if p == 'paper' else models[SHIPPED].sampling)
                .with_(seed=cfg.seed).describe() + ('' if p == 'paper' else
                                                    " (each variant: its checkpoint's)")
                for p in protocols}
    files = write(cfg.out, out, settings, cfg.command)
    return PaperTables(claims={p: out['claims'][p] for p in protocols}, files=files,
                       seconds=time.perf_counter() - t0)
