# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Joining the pre- and post-stow parts of live stows by stamp, with nothing joined wrongly.

The foresight node receives every part of a stow (context, images, masks, outcome) as its own
message; they share ``header.stamp``. :class:`StowTracker` files them by stamp and says what to
do next (predict, score, or warn), and refuses the joins that would mix two stows. A pre
phase is complete with PRE_PARTS and the induct station's optional parts the cell has
(``optional``: its side camera, its catalogue's dimensions). The refused joins:

- a second message for a part already present at a pending stamp (two stows with one stamp:
  their images cannot be told apart) rejects the stamp for ``timeout_s``; a context for a stamp
  already predicted or queued rejects the newcomer;
- a post phase is scored only against the prediction of its own stow: when the outcome of the
  stamp names another stow_id, the score is refused;
- a post phase before its pre phase is held (bounded, expiring) and scored when the
  prediction arrives; an outcome for a stamp nobody announced is kept the same way, with a
  notice;
- a complete post phase waits up to ``outcome_grace_s`` for the outcome of its stamp (another
  topic, so it may come a little later), so that the stow_id check and the DLO error have it;
  :meth:`StowTracker.release` hands out the ones whose outcome did not come.

Pure Python, thread-safe, no ROS: ``online.serving.TopicServing`` carries out the returned
:class:`Action` and hands the node plain results to publish.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
import threading
from typing import Any

from forest_model.online.sync import Dropped, EventSynchronizer

__all__ = ['OPTIONAL_PARTS', 'POST_PARTS', 'PRE_PARTS', 'Action', 'StowTracker', 'stow_of']

PRE_PARTS = ('context', 'pre_image', 'pre_masks', 'induct_image')
#: pre-stow parts that a cell's induct station may not have (its side camera, catalogue
#: dimensions): a stow waits for those the tracker is given; filed with the value None, one
#: is absent (it did not decode, or failed its checks) and the stow goes on without it.
OPTIONAL_PARTS = ('induct_side_image', 'dimensions')
POST_PARTS = ('post_image', 'post_masks')


@dataclass(frozen=True)
class Action:
    """What the caller does with a part it filed.

    kind: 'predict' (parts = the complete pre set), 'score' (parts = the post set,
    prediction = what :meth:`StowTracker.predicted` stored), 'reject' (the part is refused:
    warn with message; the stows in ``stow_ids``, if any, get no prediction), 'unscored' (a
    complete post phase that must not be scored: tell the stow_id why), 'conflict' (a
    duplicate stamp: warn; the stows in ``stow_ids`` get no prediction), 'notice' (accepted,
    but worth a warning), 'held' (accepted and kept until its counterpart arrives: warn).
    """

    kind: str
    key: int
    stow_id: str = ''
    message: str = ''
    parts: dict = field(default_factory=dict)
    prediction: Any = None
    stow_ids: tuple[str, ...] = ()


class StowTracker:
    """Files pre/post parts and outcomes by stamp; see the module docstring.

    :param stow_id_of: returns the stow_id of a context part's value.
    :param optional: the OPTIONAL_PARTS a stow waits for as well (the cell has them).
    """

    def __init__(self, *, timeout_s: float, max_pending: int, max_kept: int | None = None,
                 outcome_grace_s: float = 1.0,
                 stow_id_of: Callable[[Any], str] = lambda context: context.stow_id,
                 optional: tuple[str, ...] = ()):
        unknown = sorted(set(optional) - set(OPTIONAL_PARTS))
        if unknown:
            raise ValueError(f'optional parts: unknown {unknown}; expected some of '
                             f'{OPTIONAL_PARTS}')
        #: the parts of a complete pre phase.
        self.pre_parts = PRE_PARTS + tuple(p for p in OPTIONAL_PARTS if p in optional)
        self.timeout_s = float(timeout_s)
        self.outcome_grace_s = float(outcome_grace_s)
        self.max_pending = int(max_pending)
        self.max_kept = int(max_kept or 4 * max_pending)
        self._stow_id_of = stow_id_of
        self._pre = EventSynchronizer(self.pre_parts, timeout_s=timeout_s, max_pending=max_pending)
        self._post = EventSynchronizer(POST_PARTS, timeout_s=timeout_s, max_pending=max_pending)
        self._lock = threading.Lock()
        self._queued: dict[int, str] = {}                       # complete, not yet predicted
        self._predicted: OrderedDict[int, tuple[str, Any]] = OrderedDict()
        self._failed: OrderedDict[int, str] = OrderedDict()     # prediction failed: stow_id
        self._scored: OrderedDict[int, str] = OrderedDict()
        self._conflicted: OrderedDict[int, float] = OrderedDict()   # key -> since
        self._held: OrderedDict[int, tuple[float, dict]] = OrderedDict()   # posts before pre
        self._outcomes: OrderedDict[int, tuple[float, str, Any]] = OrderedDict()
        self._awaiting: OrderedDict[int, tuple[float, dict]] = OrderedDict()   # post, no outcome

    # -- filing ------------------------------------------------------------------------------
    def add_pre(self, key: int, part: str, value: Any, now: float) -> Action:
        """File a pre-stow part; 'predict' once the set is complete."""
        with self._lock:
            new = self._stow_id_of(value) if part == 'context' else ''
            if key in self._conflicted:
                return Action('reject', key, new, message=(
                    f'stamp {key}: {part}{stow_of(new)} refused, the stamp is used by two stows '
                    '(duplicate stamp)'), stow_ids=(new,) if new else ())
            known = self._known_stow(key)
            if known is not None:
                if new == known:
                    return Action('reject', key, known, message=(
                        f'duplicate context of stow {known!r} at stamp {key}: that stow is '
                        'complete already; ignored'))
                self._conflict(key, now)
                self._queued.pop(key, None)
                self._predicted.pop(key, None)
                self._failed[key] = known
                return Action('conflict', key, known, stow_ids=tuple(i for i in (known, new) if i),
                              message=(
                    f'duplicate stamp {key}: a second {part}{stow_of(new)} arrived for stow '
                    f'{known!r}, which is complete already; both refused and the prediction '
                    f'of {known!r} retracted (parts of two stows cannot be told apart)'))
            present = self._pre.get(key) or {}
            if part in present:
                ids = tuple(dict.fromkeys(
                    [self._stow_id_of(v) for v in (present.get('context'),
                                                   value if part == 'context' else None)
                     if v is not None]))
                self._pre.discard(key)
                self._conflict(key, now)
                return Action('conflict', key, ids[0] if ids else '', stow_ids=ids, message=(
                    f'duplicate stamp {key}: a second {part}{stow_of(new)} arrived while stow(s) '
                    f'{", ".join(repr(i) for i in ids) or "(no context yet)"} pending; both '
                    f'refused (parts of two stows cannot be told apart)'))
            complete, _ = self._pre.add(key, part, value, now)
            if complete is None:
                return Action('pending', key)
            stow_id = self._stow_id_of(complete['context'])
            self._queued[key] = stow_id
            return Action('predict', key, stow_id, parts=complete)

    def add_post(self, key: int, part: str, value: Any, now: float) -> Action:
        """File a post-stow part; 'score' once the set is complete and its prediction known."""
        with self._lock:
            if key in self._conflicted:
                return Action('reject', key, message=f'stamp {key}: {part} refused, the stamp is '
                              'used by two stows (duplicate stamp)')
            if key in self._scored or key in self._held or key in self._awaiting:
                stow = self._scored.get(key, '')
                return Action('reject', key, stow, message=(
                    f'duplicate {part} at stamp {key} (stow {stow!r}): its post phase is '
                    'already complete; ignored'))
            present = self._post.get(key) or {}
            if part in present:
                self._post.discard(key)
                return Action('reject', key, message=(
                    f'duplicate {part} at stamp {key}: the post phase of two stows cannot be '
                    'told apart; both refused'))
            complete, _ = self._post.add(key, part, value, now)
            if complete is None:
                return Action('pending', key)
            if key in self._predicted:
                return self._score_action(key, complete, now)
            if key in self._failed:
                return Action('unscored', key, self._failed[key], message=(
                    f'post phase at stamp {key} (stow {self._failed[key]!r}): its prediction '
                    'failed or was withdrawn, not scored'))
            self._held[key] = (now, complete)
            self._bound(self._held, self.max_pending)
            stow = self._queued.get(key) or self._pre_stow_id(key)
            waiting = 'its prediction is coming' if key in self._queued else (
                f'held up to {self.timeout_s:g} s for its pre phase')
            return Action('held', key, stow, message=(
                f'post-stow images without a pre-stow prediction at stamp {key}'
                f'{f" (stow {stow!r})" if stow else ""}: {waiting}'))

    def add_outcome(self, key: int, stow_id: str, outcome: Any, now: float) -> Action:
        """File a StowOutcome; a 'notice' when its stamp is unknown or names another stow."""
        with self._lock:
            self._outcomes[key] = (now, stow_id, outcome)
            self._bound(self._outcomes, self.max_kept)
            waiting = self._awaiting.pop(key, None)
            if waiting is not None:   # its post phase was waiting for it
                return self._score_action(key, waiting[1], now)
            known = self._known_stow(key) or self._scored.get(key) or self._pre_stow_id(key)
            if not known and key not in self._pre and key not in self._held \
                    and key not in self._post:
                return Action('notice', key, stow_id, message=(
                    f'outcome for unknown stamp {key} (stow {stow_id!r}): kept '
                    f'{self.timeout_s:g} s for its stow'))
            if known and stow_id and known != stow_id:
                return Action('notice', key, stow_id, message=(
                    f'outcome at stamp {key} names stow {stow_id!r}, but the stamp belongs to '
                    f'stow {known!r}; the post phase will not be scored against it'))
            return Action('accepted', key, stow_id)

    # -- results -----------------------------------------------------------------------------
    def wanted(self, key: int) -> bool:
        """Whether a queued stow still wants its prediction (a duplicate stamp withdraws it)."""
        with self._lock:
            return key in self._queued

    def predicted(self, key: int, prediction: Any, now: float = 0.0) -> Action:
        """Store the prediction of a queued stow.

        :returns: 'stored'; 'score' when its post phase waits; 'withdrawn' when the stow was
            withdrawn meanwhile (duplicate stamp): do not publish the prediction.
        """
        with self._lock:
            stow_id = self._queued.pop(key, None)
            if stow_id is None:
                return Action('withdrawn', key, self._failed.get(key, ''))
            self._predicted[key] = (stow_id, prediction)
            self._bound(self._predicted, self.max_kept)
            held = self._held.pop(key, None)
            if held is None:
                return Action('stored', key, stow_id)
            action = self._score_action(key, held[1], now)
            return Action('stored', key, stow_id) if action.kind == 'pending' else action

    def failed(self, key: int) -> Action | None:
        """The prediction of a queued stow failed (or was dropped): its post phase is refused.

        :returns: an 'unscored' action when its post phase was held waiting for it.
        """
        with self._lock:
            stow_id = self._queued.pop(key, None)
            if stow_id is None:
                return None
            self._failed[key] = stow_id
            self._bound(self._failed, self.max_kept)
            if self._held.pop(key, None) is None:
                return None
            return Action('unscored', key, stow_id, message=(
                f'post phase at stamp {key} (stow {stow_id!r}): its prediction failed, not '
                'scored'))

    def stow_id_at(self, key: int) -> str:
        """The stow_id filed for a stamp (queued, predicted, scored or pending), or ''."""
        with self._lock:
            return (self._known_stow(key) or self._scored.get(key) or self._pre_stow_id(key)
                    or '')

    def outcome(self, key: int) -> Any:
        """The outcome filed for a stamp, or None."""
        with self._lock:
            entry = self._outcomes.get(key)
            return None if entry is None else entry[2]

    def release(self, now: float) -> list[Action]:
        """'score' actions for the post phases that waited outcome_grace_s for no outcome."""
        with self._lock:
            late = [k for k, (t, _) in self._awaiting.items() if now - t >= self.outcome_grace_s]
            return [self._scored_now(k, self._awaiting.pop(k)[1]) for k in late]

    def expire(self, now: float) -> list[Dropped]:
        """Drop incomplete sets, held post phases and conflicts older than the timeout."""
        dropped = self._pre.expire(now) + self._post.expire(now)
        with self._lock:
            for key in [k for k, (t, _) in self._held.items() if now - t > self.timeout_s]:
                _, parts = self._held.pop(key)
                dropped.append(Dropped(key, tuple(parts), self.pre_parts, 'post phase '
                                       f'without a pre phase for {self.timeout_s:g} s'))
            for key in [k for k, t in self._conflicted.items() if now - t > self.timeout_s]:
                del self._conflicted[key]
            for key in [k for k, (t, _, _) in self._outcomes.items()
                        if now - t > self.timeout_s and self._known_stow(k) is None
                        and k not in self._scored]:
                del self._outcomes[key]
        return dropped

    def counts(self) -> dict[str, int]:
        """Sizes of the stores, for a status report."""
        with self._lock:
            return {'pending_sets': len(self._pre) + len(self._post),
                    'held_posts': len(self._held), 'conflicted_stamps': len(self._conflicted),
                    'outcomes': len(self._outcomes), 'awaiting_outcome': len(self._awaiting)}

    # -- internals (lock held) -------------------------------------------------------------------
    def _score_action(self, key: int, parts: dict, now: float) -> Action:
        """Score now when the outcome is known (or no grace is given), else wait for it."""
        stow_id = self._predicted[key][0]
        if key not in self._outcomes and self.outcome_grace_s > 0:
            self._awaiting[key] = (now, parts)
            self._bound(self._awaiting, self.max_pending)
            return Action('pending', key, stow_id)
        return self._scored_now(key, parts)

    def _scored_now(self, key: int, parts: dict) -> Action:
        if key not in self._predicted:    # evicted or withdrawn meanwhile
            return Action('reject', key, message=f'post phase at stamp {key}: its prediction '
                          'is no longer kept, not scored')
        stow_id, prediction = self._predicted[key]
        self._scored[key] = stow_id
        self._bound(self._scored, self.max_kept)
        entry = self._outcomes.get(key)
        if entry is not None and entry[1] and entry[1] != stow_id:
            return Action('unscored', key, stow_id, message=(
                f'post phase at stamp {key} belongs to stow {entry[1]!r} (its outcome), the '
                f'prediction to stow {stow_id!r}: not scored'))
        return Action('score', key, stow_id, parts=parts, prediction=prediction)

    def _known_stow(self, key: int) -> str | None:
        if key in self._queued:
            return self._queued[key]
        if key in self._predicted:
            return self._predicted[key][0]
        return self._failed.get(key)

    def _pre_stow_id(self, key: int) -> str:
        context = (self._pre.get(key) or {}).get('context')
        return '' if context is None else self._stow_id_of(context)

    def _conflict(self, key: int, now: float) -> None:
        self._conflicted[key] = now
        self._bound(self._conflicted, self.max_kept)

    @staticmethod
    def _bound(store: OrderedDict, limit: int) -> None:
        while len(store) > limit:
            store.popitem(last=False)


def stow_of(stow_id: str) -> str:
    """' (stow 'ID')' for messages, '' when the stow is not known."""
    return f' (stow {stow_id!r})' if stow_id else ''
