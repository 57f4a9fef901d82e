# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""How a serving node answers: request limits, the work and response-size budgets, the
sampling a prediction runs with, and which stows are answered from copy-paste + gravity.

``ServingPolicy`` holds the node's decisions without ROS: foresight_node hands it the
validated requests and its parameters (``configure``) and publishes what it returns.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
import math
import threading
from typing import Any

import numpy as np

from forest_model.errors import ConfigError, ForestError, InvalidInputError
from forest_model.online.engine import Foresight, ForesightEngine, SelfScore, StowQuery
from forest_model.online.fallback import FALLBACK_MODEL, FallbackMonitor, FallbackRule, mode_name
from forest_model.online.pod_inputs import PodGroups, group_by_bin
from forest_model.settings import check, override, setting
from forest_model.types import StowIntent, StowMode
from forest_model.world.sampling import SamplingConfig

__all__ = ['Answer', 'RequestLimits', 'SelfScored', 'ServingPolicy', 'item_fallback']


@dataclass(frozen=True)
class RequestLimits:
    """What one request may ask of a node."""

    max_candidates: int = setting(16, 'largest K accepted by PredictStow', low=1, high=64)
    max_pod_candidates: int = setting(64, 'largest number of candidates over all bins '
                                      'accepted by PredictPod', low=1, high=512)
    max_work: int = setting(3200, 'work budget of one prediction: K candidates x samples x '
                            'steps (the planner default 8 x 4 x 2 = 64, the topic default '
                            '1 x 16 x 10 = 160); larger requests are refused with '
                            'success=false', low=1, high=10**7)
    max_image_pixels: int = setting(2048 * 2048, 'largest input image (width x height) '
                                    'accepted on any topic or request; also bounds the size '
                                    'of every output image', low=1, high=4096 * 4096)
    max_response_mb: int = setting(256, 'largest PredictStow response (K x (slots + 6) bytes '
                                   'per pixel) accepted, in MB', low=1, high=65536)

    def __post_init__(self) -> None:
        check(self)


#: how a warning names the view of the induct station an item was read from
#: (Foresight.item_source).
_VIEWS = {'side': 'the side view', 'top+dimensions': 'the top view and the catalogue edges',
          'top': 'the top view', 'item_mask': 'the item mask'}


def item_fallback(result: Foresight) -> str | None:
    """Why a result's item was read from a lesser view of the induct station than it was
    given (a side image that shows no item, catalogue edges that fit no bin), naming the view
    it was read from; None when nothing was passed over."""
    if not result.item_warnings:
        return None
    view = _VIEWS.get(result.item_source, repr(result.item_source))
    return f'item read from {view}: ' + '; '.join(result.item_warnings)


def _slots(pre_labels: np.ndarray) -> int:
    """Slots of a prediction on this label image: its items and the new one."""
    return int(np.count_nonzero(np.bincount(pre_labels.ravel())[1:])) + 1


@dataclass
class Answer:
    """What a stow is answered with: the published result, FOREST's own prediction (also
    made on fallback, for the self-score) and the (model, message) of a CP+G answer."""

    result: Foresight
    forest: Foresight | None = None
    fallback: tuple[str, str] | None = None


@dataclass
class SelfScored:
    """A prediction scored against the observed post-stow state (or why it was not)."""

    score: SelfScore | None = None
    #: predicted minus true DLO (m); NaN when the true one is not known.
    dlo_error_m: float = math.nan
    error: str | None = None
    #: the log line of a fallback state change it caused.
    change: str | None = None


@dataclass
class ServingPolicy:
    """The decisions of a node serving an engine (see the module docstring)."""

    engine: ForesightEngine
    limits: RequestLimits = field(default_factory=RequestLimits)
    #: SamplingConfig field -> value or settings.CHECKPOINT (the checkpoint's).
    sampling_settings: Mapping[str, Any] = field(default_factory=dict)
    #: 'auto': a mode measured worse than CP+G is answered from CP+G; 'off': never.
    fallback_mode: str = 'off'
    rule: FallbackRule = field(default_factory=FallbackRule)
    #: requests refused for their work.
    over_budget: int = 0

    def __post_init__(self) -> None:
        self.monitor = FallbackMonitor(self.rule)
        self._lock = threading.Lock()
        #: the last self-scores (n_iou, baseline_n_iou), for the status.
        self.scores: deque[tuple[float, float]] = deque(maxlen=1000)

    def configure(self, *, limits: RequestLimits | None = None,
                  sampling_settings: Mapping[str, Any] | None = None,
                  fallback_mode: str | None = None, rule: FallbackRule | None = None,
                  log: Callable[[str], None] | None = None) -> None:
        """New settings (None: unchanged); a changed rule is applied to the scores so far, and
        each mode whose state it changes is logged."""
        self.limits = limits or self.limits
        if sampling_settings is not None:
            override(self.engine.model.sampling, sampling_settings)   # checked now
            self.sampling_settings = dict(sampling_settings)
        self.fallback_mode = fallback_mode or self.fallback_mode
        if rule is not None and rule != self.monitor.rule:
            before = {mode: self.monitor.comparison(mode).state for mode in StowMode}
            self.monitor.set_rule(rule)
            self.rule = rule
            for mode, state in before.items():
                after = self.monitor.comparison(mode).state
                if after != state and log is not None:
                    log(f'{mode_name(mode)}: self-score state {state} -> {after} under {rule}')

    # -- requests --------------------------------------------------------------------------
    def sampling(self, *, steps: int | None = None, samples: int | None = None,
                 seed: int | None = None) -> SamplingConfig:
        """The checkpoint's sampling config with the node's settings and the call's steps,
        samples and seed (None: the checkpoint's)."""
        return override(self.engine.model.sampling, self.sampling_settings, steps=steps,
                        samples=samples, seed=seed)

    def check_work(self, k: int, samples: int, steps: int) -> None:
        """InvalidInputError when K x samples x steps exceeds max_work."""
        work, limit = k * samples * steps, self.limits.max_work
        if work > limit:
            with self._lock:
                self.over_budget += 1
            raise InvalidInputError(f'work K x samples x steps = {k} x {samples} x {steps} = '
                                    f'{work} exceeds max_work = {limit}')

    def request(self, k: int, *, steps: int, samples: int, seed: int,
                defaults: SamplingConfig) -> SamplingConfig:
        """The sampling of a request of K candidates: its steps, samples and seed (0, 0 and
        < 0: the node's defaults), checked against the limits."""
        if not 1 <= k <= self.limits.max_candidates:
            raise InvalidInputError(f'candidates: K = {k}, expected 1 to '
                                    f'{self.limits.max_candidates}')
        sampling = self._requested(steps, samples, seed, defaults)
        self.check_work(k, sampling.samples, sampling.steps)
        return sampling

    def _requested(self, steps: int, samples: int, seed: int,
                   defaults: SamplingConfig) -> SamplingConfig:
        """A request's steps, samples and seed (0, 0 and < 0: defaults'), checked."""
        try:
            return self.sampling(steps=int(steps) or defaults.steps,
                                 samples=int(samples) or defaults.samples,
                                 seed=int(seed) if seed >= 0 else defaults.seed)
        except ConfigError as exc:
            raise InvalidInputError(str(exc)) from exc

    def pod_request(self, n_bins: int, candidate_bin: Sequence[int],
                    intents: Sequence[StowIntent], *, steps: int, samples: int, seed: int,
                    defaults: SamplingConfig) -> tuple[PodGroups, SamplingConfig]:
        """A PredictPod request's candidates grouped by bin, and its sampling (as
        ``request``'s; the work budget counts every candidate of every bin)."""
        groups = group_by_bin(intents, candidate_bin, n_bins,
                              max_candidates=self.limits.max_pod_candidates)
        sampling = self._requested(steps, samples, seed, defaults)
        self.check_work(len(intents), sampling.samples, sampling.steps)
        return groups, sampling

    def answer_pod(self, queries: Sequence[StowQuery], groups: PodGroups,
                   sampling: SamplingConfig, *,
                   hold: AbstractContextManager | None = None) -> list[Foresight]:
        """FOREST's prediction of every candidate of a pod request in one batched call
        (groups' queries in order), in request order. A pod request is never answered from
        copy-paste + gravity."""
        if len(queries) != len(groups.bins):
            raise InvalidInputError(f'answer_pod: {len(queries)} queries for '
                                    f'{len(groups.bins)} bins')
        mb = sum(len(i) * (_slots(q.pre_labels) + 6) * q.pre_labels.size
                 for q, i in zip(queries, groups.intents)) / 1e6
        if mb > self.limits.max_response_mb:
            raise InvalidInputError(f'response: {mb:.0f} MB over all bins exceeds '
                                    f'max_response_mb = {self.limits.max_response_mb}')
        with hold or nullcontext():
            results = self.engine.predict_pod(queries, groups.intents, sampling=sampling)
        return groups.in_request_order(results)

    def check_response(self, k: int, pre_labels: np.ndarray) -> None:
        """InvalidInputError when K results at the size of pre_labels exceed max_response_mb
        (slot masks, label image (2 bytes), probability (4) per pixel)."""
        slots = _slots(pre_labels)
        mb = k * (slots + 6) * pre_labels.size / 1e6
        if mb > self.limits.max_response_mb:
            raise InvalidInputError(f'response: K = {k} x {slots} slots x {pre_labels.size} '
                                    f'pixels = {mb:.0f} MB exceeds max_response_mb = '
                                    f'{self.limits.max_response_mb}')

    # -- answers ---------------------------------------------------------------------------
    def fallback_for(self, mode: StowMode) -> tuple[str, str] | None:
        """(model, message) of a CP+G answer when mode is answered from CP+G now, else None."""
        if self.fallback_mode != 'auto' or not self.monitor.falls_back(mode):
            return None
        what = mode_name(mode).replace('_', ' ') + 's'
        return (f'{FALLBACK_MODEL} (fallback: FOREST measured worse on {what})',
                f'answered from {FALLBACK_MODEL}, not {self.engine.name}: '
                + self.monitor.comparison(mode).reason(self.monitor.rule))

    def answer(self, query: StowQuery, intents: Sequence[StowIntent],
               sampling: SamplingConfig, *, always_forest: bool = False,
               hold: AbstractContextManager | None = None) -> list[Answer]:
        """One answer per intent, in order: FOREST's, or CP+G's where its mode falls back.

        :param always_forest: FOREST predicts the fallen-back intents too (a topic stow: its
            self-score decides when to switch back); their latency adds up.
        :param hold: held around the predictions (e.g. the node's priority gate).
        """
        fallbacks = [self.fallback_for(i.mode) for i in intents]
        forest_of = [i for i, f in zip(intents, fallbacks) if always_forest or f is None]
        baseline_of = [i for i, f in zip(intents, fallbacks) if f is not None]
        with hold or nullcontext():
            forest = iter(self.engine.predict(query, forest_of, sampling=sampling)
                          if forest_of else ())
            baseline = iter(self.engine.predict_baseline(query, baseline_of)
                            if baseline_of else ())
        out = []
        for f in fallbacks:
            mine = next(forest) if always_forest or f is None else None
            if f is None:
                out.append(Answer(mine, mine))
                continue
            result = next(baseline)
            if mine is not None:
                result.latency_ms += mine.latency_ms
            out.append(Answer(result, mine, f))
        return out

    def scored(self, mode: StowMode, n_iou: float, baseline_n_iou: float) -> str | None:
        """Add a self-score; the log line when it changes the mode's state, else None."""
        with self._lock:
            self.scores.append((float(n_iou), float(baseline_n_iou)))
        before = self.monitor.comparison(mode).state
        after = self.monitor.add(mode, n_iou, baseline_n_iou)
        if after.state == before:
            return None
        return (f'{mode_name(mode)}: self-score state {before} -> {after.state} (fallback: '
                f'{self.fallback_mode}): {after.reason(self.monitor.rule)}')

    def self_score(self, query: StowQuery, intent: StowIntent, forest: Foresight,
                   post_rgb: np.ndarray, post_labels: np.ndarray,
                   dlo_m: float | None = None) -> SelfScored:
        """Score FOREST's prediction of a stow against what was observed after it (and the
        DLO against dlo_m, the true LO change, when known) and add it to the comparison."""
        try:
            score = self.engine.score(query, intent, forest, post_rgb, post_labels)
        except ForestError as exc:
            return SelfScored(error=str(exc))
        change = self.scored(intent.mode, score.n_iou, score.baseline_n_iou)
        return SelfScored(score, math.nan if dlo_m is None else forest.dlo_m - dlo_m,
                          change=change)

    def status(self) -> dict[str, str]:
        """The mean self-scores; per mode the window's size and means, the bound and the
        state; the fallback mode."""
        with self._lock:
            n_iou = [s[0] for s in self.scores]
            base = [s[1] for s in self.scores]
        out = {'mean_n_iou': f'{sum(n_iou) / len(n_iou):.4f}' if n_iou else 'nan',
               'mean_baseline_n_iou': f'{sum(base) / len(base):.4f}' if base else 'nan',
               'fallback': self.fallback_mode}
        for mode in StowMode:
            c, name = self.monitor.comparison(mode), mode_name(mode)
            out.update({
                f'{name}_window_count': str(c.count),
                f'{name}_mean_n_iou': f'{c.mean_n_iou:.4f}',
                f'{name}_mean_baseline_n_iou': f'{c.mean_baseline_n_iou:.4f}',
                f'{name}_difference_upper_bound': f'{c.upper_bound:.4f}',
                f'{name}_state': 'fallback' if self.fallback_for(mode) else 'forest'})
        out['over_budget'] = str(self.over_budget)
        return out
