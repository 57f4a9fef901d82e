# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The stows an evaluation scores: stage 1 on bags into a cache (built or reused), then the
successful stows that fit the model; and metrics as strict JSON."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from forest_model.errors import InvalidInputError
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.dataset import BuildSummary, build_dataset
from forest_model.stage1.sample import Sample

__all__ = ['EvalSamples', 'finite_json', 'stage1_samples']


@dataclass
class EvalSamples:
    """The stows to score and what stage 1 left out."""

    summary: BuildSummary
    samples: list[Sample]
    #: failed stows left out (the paper keeps successful stows only).
    failed: int
    #: stows with more slots than the model holds, left out.
    too_many_slots: int


def stage1_samples(bags: Sequence[str | Path], cache_dir: Path, config: Stage1Config, *,
                   max_slots: int | None = None, max_events: int | None = None) -> EvalSamples:
    """Stage 1 on bags into cache_dir (built or reused), then the stows to score: the
    successful ones (as the paper), the first max_events of them, those with at most
    max_slots slots. InvalidInputError when none is left."""
    summary = build_dataset(bags, cache_dir, config)
    cached = list(SampleCache(cache_dir))
    samples = [s for s in cached if s.success]  # the paper keeps successful stows only
    failed = len(cached) - len(samples)
    if max_events is not None:
        samples = samples[:max(0, max_events)]
    skipped = 0
    if max_slots is not None:
        kept = [s for s in samples if s.n_slots <= max_slots]
        skipped, samples = len(samples) - len(kept), kept
    if not samples:
        raise InvalidInputError(f'--bags: stage 1 kept no samples from {list(map(str, bags))}')
    return EvalSamples(summary, samples, failed, skipped)


def finite_json(obj: Any) -> Any:
    """NaN/inf -> None so that metrics.json is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj
