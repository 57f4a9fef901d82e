# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What foresight_node does with its topic stows, without ROS.

:class:`TopicServing` files the decoded parts with a :class:`~forest_model.online.tracker.
StowTracker`, carries out every action the tracker returns (queue a prediction or a score for
the one inference worker, refuse, warn, tell a stow why it gets no prediction or no score),
runs the queued jobs through the :class:`~forest_model.online.policy.ServingPolicy` and hands
each result to a :class:`Sink` as plain data: :class:`Prediction`, :class:`Score`,
:class:`Failure` (no prediction, and why), :class:`Unscored` (no score, and why), log lines and
the parts to record. The node's sink turns them into messages; it never looks at an action.

Every warning of a refused or failed stow is counted (``errors`` and the counter of its kind,
:data:`COUNTS`), as the node's ``/diagnostics`` report them.

The induct station's optional parts (``tracker.OPTIONAL_PARTS``) are waited for where the cell
has them (``optional``) and otherwise ignored (counted in ``ignored``, no error). One that does
not decode or fails its checks costs only itself: it is filed as absent, with a warning
(``unusable_parts``), and its stow is predicted from what else the station saw; a prediction
whose item was read from a lesser view than it was given (a side image that shows no item) is
told in a warning (``item_fallbacks``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import time
from typing import Any, NamedTuple, Protocol

import numpy as np

from forest_model.errors import ForestError
from forest_model.online.engine import StowQuery, overlay_path
from forest_model.online.policy import Answer, SelfScored, ServingPolicy, item_fallback
from forest_model.online.sync import Backlog, Counts, LatencyStats
from forest_model.online.tracker import OPTIONAL_PARTS, Action, StowTracker, stow_of
from forest_model.types import StowIntent
from forest_model.world.sampling import SamplingConfig

__all__ = ['COUNTS', 'Failure', 'Filed', 'Job', 'Prediction', 'Score', 'Sink', 'TopicServing',
           'Unscored']

#: The counters of a serving node, in its /diagnostics order.
COUNTS = ('events', 'predictions', 'requests', 'scores', 'errors', 'dropped', 'decode_errors',
          'rejected', 'notices', 'outcomes', 'backlog_dropped', 'ignored', 'unusable_parts',
          'item_fallbacks')


class Filed(NamedTuple):
    """One part of a stow as the node files it: its decoded value (a context's has
    ``stow_id``; an image's is the array) and its raw bytes and arrival, for the recording."""

    value: Any
    raw: bytes = b''
    received_ns: int = 0


@dataclass(frozen=True)
class Job:
    """A complete topic stow for the inference worker: 'predict' (parts: the pre phase) or
    'score' (parts: the post phase, prediction: what the prediction stored)."""

    kind: str
    key: int
    parts: dict
    prediction: Any = None


@dataclass(frozen=True)
class Failure:
    """A stow that gets no prediction, and why; ``context`` is its context part's value when
    known (its header stamps the message), ``record``: record it as well."""

    key: int
    stow_id: str
    reason: str
    context: Any = None
    record: bool = False


@dataclass(frozen=True)
class Unscored:
    """A complete post phase that is not scored, and why."""

    key: int
    stow_id: str
    reason: str


@dataclass(frozen=True)
class Prediction:
    """A topic stow's answer (its result, DLO) and the overlay of it."""

    key: int
    context: Any
    answer: Answer
    overlay: np.ndarray


@dataclass(frozen=True)
class Score:
    """The online score of a prediction (or why it could not be scored: ``scored.error``)."""

    key: int
    context: Any
    scored: SelfScored


class Sink(Protocol):
    """Where the results go: the node's publishers, recording and log."""

    def warning(self, text: str) -> None: ...

    def info(self, text: str) -> None: ...

    def record(self, parts: dict) -> None: ...

    def failure(self, failure: Failure) -> None: ...

    def unscored(self, unscored: Unscored) -> None: ...

    def prediction(self, prediction: Prediction) -> None: ...

    def score(self, score: Score) -> None: ...


class TopicServing:
    """The topic stows of a serving node: filing, the worker's jobs, their results.

    :param query_of: the query and intent of a complete pre phase (its parts, as filed).
    :param timeout_s, max_pending: the tracker's (StowTracker).
    :param max_backlog: most jobs queued for the worker; beyond it the oldest is dropped and
        its stow told why.
    :param optional: the induct station's optional parts the cell has (tracker.OPTIONAL_PARTS):
        every stow waits for them.
    """

    def __init__(self, policy: ServingPolicy, sink: Sink, *,
                 query_of: Callable[[dict], tuple[StowQuery, StowIntent]], timeout_s: float,
                 max_pending: int, max_backlog: int, optional: tuple[str, ...] = ()):
        self.policy, self.sink, self.query_of = policy, sink, query_of
        self.tracker = StowTracker(timeout_s=timeout_s, max_pending=max_pending,
                                   stow_id_of=lambda part: part.value.stow_id,
                                   optional=optional)
        self.backlog = Backlog(max_backlog)
        self.counts, self.latency = Counts(COUNTS), LatencyStats()
        self._told_ignored: set[str] = set()

    def warn(self, text: str, *counts: str) -> None:
        """A warning counted as an error (and under counts)."""
        self.counts.add('errors', *counts)
        self.sink.warning(text)

    # -- filing (the subscriptions' callbacks) ----------------------------------------------
    def takes(self, part: str) -> bool:
        """Whether a message of this part is read at all: an optional part of the induct
        station that the cell does not have is not (it is counted as ``ignored``; the first
        one of each part is logged)."""
        if part not in OPTIONAL_PARTS or part in self.tracker.pre_parts:
            return True
        self.counts.add('ignored')
        if part not in self._told_ignored:
            self._told_ignored.add(part)
            self.sink.info(f'{part}: ignored, the cell is not configured to have it (every '
                           'message of it is counted as ignored)')
        return False

    def add_part(self, key: int, part: str, filed: Filed, now: float) -> None:
        """File a decoded pre- or post-stow part and do what the tracker says."""
        add = self.tracker.add_pre if part in self.tracker.pre_parts else self.tracker.add_post
        self._act(add(key, part, filed, now))

    def add_outcome(self, key: int, stow_id: str, outcome: Any, now: float) -> None:
        """File a decoded StowOutcome (``lo_before_m``, ``lo_after_m``)."""
        self.counts.add('outcomes')
        self._act(self.tracker.add_outcome(key, stow_id, outcome, now))

    def undecodable(self, part: str, key: int | None, text: str) -> None:
        """A message that did not decode (text names its topic; key: its stamp as read from
        its raw header, None when unreadable): refused, or an optional part filed as absent
        under its stamp."""
        if part in OPTIONAL_PARTS and key is not None:
            self._absent(key, part, text, 'decode_errors')
        else:
            self.warn(text, 'decode_errors', 'rejected')

    def refuse(self, key: int, what: str, stow_id: str, reason: object,
               part: str = '') -> None:
        """A part at stamp key that failed its checks (stow_id: its own, if it names one);
        an optional part is filed as absent instead, and its stow goes on without it."""
        if part in OPTIONAL_PARTS:
            return self._absent(key, part, f'{what}: {reason}')
        stow_id = stow_id or self.tracker.stow_id_at(key)
        self.warn(f'{what} at stamp {key}{stow_of(stow_id)}: {reason}', 'rejected')

    def _absent(self, key: int, part: str, text: str, *counts: str) -> None:
        """Warn, and file an optional part as absent: its stow is read without it."""
        stow = stow_of(self.tracker.stow_id_at(key))
        self.warn(f'{text}; {part} at stamp {key}{stow} filed as absent: the stow goes on '
                  'without it', 'unusable_parts', *counts)
        self.add_part(key, part, Filed(None), time.monotonic())

    def tick(self, now: float) -> None:
        """Score the post phases whose outcome never came; drop what timed out, warning."""
        for action in self.tracker.release(now):
            self._act(action)
        for d in self.tracker.expire(now):
            self.counts.add('dropped')
            what = ('the post phase' if d.missing == self.tracker.pre_parts else   # no pre phase
                    f'incomplete stow{stow_of(self.tracker.stow_id_at(d.key))}')
            self.sink.warning(f'dropped {what} at stamp {d.key}: {d.reason}; have '
                              f'{list(d.present)}, missing {list(d.missing)}')

    def _act(self, action: Action) -> None:
        """Carry out what the tracker said about a filed part (see StowTracker)."""
        if action.kind in ('predict', 'score'):
            job = Job(action.kind, action.key, action.parts, action.prediction)
            for old in self.backlog.put(job):
                self.counts.add('backlog_dropped')
                stow_id = (old.parts['context'].value.stow_id if 'context' in old.parts
                           else self.tracker.stow_id_at(old.key))
                self._failed(old, f'backlog full (max_backlog = {self.backlog.max_len}): '
                                  f'dropped the oldest queued {old.kind} of stamp '
                                  f'{old.key}{stow_of(stow_id)}')
        elif action.kind in ('conflict', 'reject'):
            self.warn(action.message, 'rejected')
            for stow_id in action.stow_ids:   # no prediction for them; say why
                self.sink.failure(Failure(action.key, stow_id, action.message))
        elif action.kind == 'unscored':
            self._unscored(action)
        elif action.kind in ('notice', 'held'):
            self.warn(action.message, 'notices')

    def _unscored(self, action: Action) -> None:
        self.warn(action.message, 'rejected')
        self.sink.unscored(Unscored(action.key, action.stow_id, action.message))

    # -- the inference worker ---------------------------------------------------------------
    def next_job(self) -> Job | None:
        """The oldest queued job; None once closed."""
        return self.backlog.get()

    def run(self, job: Job, *, sampling: SamplingConfig, overlay_dir: str = '') -> None:
        """Predict or score a queued stow; any failure is told to its stow, never raised.

        :param sampling: of a prediction (the node's steps, samples and seed).
        :param overlay_dir: also write each overlay as PNG into this folder ('' = off).
        """
        try:
            if job.kind == 'predict':
                self._predict(job, sampling, overlay_dir)
            else:
                self._score(job)
        except ForestError as exc:
            self._failed(job, str(exc))
        except Exception as exc:  # noqa: BLE001 - the node keeps serving whatever happens
            self._failed(job, f'unexpected {type(exc).__name__}: {exc}')

    def _failed(self, job: Job, reason: str) -> None:
        """Warn, and tell subscribers that this stow got no prediction (and why)."""
        key = job.key
        if job.kind != 'predict':
            self.warn(f'stamp {key}{stow_of(self.tracker.stow_id_at(key))}: not scored: '
                      f'{reason}')
            return
        held, context = self.tracker.failed(key), job.parts['context'].value
        self.warn(f'stamp {key}{stow_of(context.stow_id)}: {reason}')
        self.sink.failure(Failure(key, context.stow_id, reason, context, record=True))
        if held is not None:
            self._unscored(held)

    def _predict(self, job: Job, sampling: SamplingConfig, overlay_dir: str) -> None:
        key, parts = job.key, job.parts
        context = parts['context'].value
        if not self.tracker.wanted(key):
            return   # withdrawn (duplicate stamp): the failure was published with the warning
        self.counts.add('events')
        self.policy.check_work(1, sampling.samples, sampling.steps)
        query, intent = self.query_of(parts)
        answer = self.policy.answer(query, [intent], self.policy.sampling(
            steps=sampling.steps, samples=sampling.samples, seed=sampling.seed),
            always_forest=True)[0]
        after = self.tracker.predicted(key, (query, intent, answer.forest, context),
                                       time.monotonic())
        if after.kind == 'withdrawn':
            self.warn(f'stamp {key}{stow_of(context.stow_id)}: prediction withdrawn before it '
                      'was published (duplicate stamp)')
            return
        self.latency.add(answer.result.latency_ms)
        self.counts.add('predictions')
        fell_back = item_fallback(answer.result)   # e.g. a side image that shows no item
        if fell_back is not None:
            self.counts.add('item_fallbacks')
            self.sink.warning(f'stamp {key}{stow_of(context.stow_id)}: {fell_back}')
        self.sink.record(parts)   # recorded once the model accepted them: they read back
        engine = self.policy.engine
        overlay = engine.overlay(query, answer.result)
        self.sink.prediction(Prediction(key, context, answer, overlay))
        if overlay_dir:   # written after the result is published
            engine.save_overlay(overlay_path(overlay_dir, key, context.stow_id), overlay)
        if after.kind == 'score':   # its post phase came first
            self.run(Job('score', key, after.parts, after.prediction), sampling=sampling)
        elif after.kind == 'unscored':
            self._unscored(after)

    def _score(self, job: Job) -> None:
        query, intent, result, context = job.prediction
        parts = job.parts
        self.sink.record(parts)
        outcome = self.tracker.outcome(job.key)
        got = self.policy.self_score(query, intent, result, parts['post_image'].value,
                                     parts['post_masks'].value, None if outcome is None else
                                     outcome.lo_after_m - outcome.lo_before_m)
        if got.error is not None:
            self.sink.warning(f'stamp {job.key}{stow_of(context.stow_id)}: not scored: '
                              f'{got.error}')
        else:
            self.counts.add('scores')
        if got.change:
            self.sink.info(got.change)
        self.sink.score(Score(job.key, context, got))

    # -- status, shutdown -------------------------------------------------------------------
    def status(self) -> dict[str, str]:
        """Latency percentiles, the backlog and the tracker's stores, for /diagnostics."""
        pct, tracked = self.latency.percentiles(), self.tracker.counts()
        return {**{f'latency_p{q}_ms': f'{pct[q]:.1f}' for q in (50, 90, 99)},
                'backlog': str(len(self.backlog)),
                **{k: str(tracked[k]) for k in ('pending_sets', 'held_posts',
                                                'conflicted_stamps', 'awaiting_outcome')}}

    def close(self) -> None:
        """Wake the worker: next_job returns None."""
        self.backlog.close()
