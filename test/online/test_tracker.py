# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""StowTracker joins the parts of one stow and never those of two (no DDS needed)."""

from types import SimpleNamespace

import pytest

from forest_model.online.tracker import OPTIONAL_PARTS, PRE_PARTS, StowTracker


def ctx(stow_id):
    return SimpleNamespace(stow_id=stow_id)


def tracker():
    return StowTracker(timeout_s=5.0, max_pending=4)


def pre(t, key, stow_id, now=0.0, skip=()):
    actions = [t.add_pre(key, 'context', ctx(stow_id), now)]
    for part in ('pre_image', 'pre_masks', 'induct_image'):
        if part not in skip:
            actions.append(t.add_pre(key, part, f'{stow_id}-{part}', now))
    return actions


def test_a_complete_stow_is_predicted_then_scored():
    t = tracker()
    actions = pre(t, 1, 'a')
    assert [a.kind for a in actions] == ['pending'] * 3 + ['predict']
    assert actions[-1].stow_id == 'a' and actions[-1].parts['pre_image'] == 'a-pre_image'
    assert t.predicted(1, 'prediction-a').kind == 'stored'
    assert t.add_outcome(1, 'a', 'outcome-a', 0.1).kind == 'accepted'
    assert t.add_post(1, 'post_image', 'p', 0.2).kind == 'pending'
    score = t.add_post(1, 'post_masks', 'm', 0.2)
    assert score.kind == 'score' and score.prediction == 'prediction-a'
    assert t.outcome(1) == 'outcome-a'
    again = t.add_post(1, 'post_image', 'p2', 0.3)
    assert again.kind == 'reject' and 'already complete' in again.message


def test_duplicate_stamps_are_refused_not_mixed():
    t = tracker()
    assert t.add_pre(5, 'context', ctx('a'), 0.0).kind == 'pending'
    assert t.add_pre(5, 'pre_image', 'b-image', 0.0).kind == 'pending'
    conflict = t.add_pre(5, 'context', ctx('b'), 0.0)
    assert conflict.kind == 'conflict' and conflict.stow_ids == ('a', 'b')
    assert 'duplicate stamp 5' in conflict.message and "'b'" in conflict.message
    # every later part of the stamp is refused until it expires
    for part in ('pre_masks', 'induct_image', 'pre_image'):
        assert t.add_pre(5, part, 'x', 0.1).kind == 'reject'
    assert t.counts()['conflicted_stamps'] == 1
    t.expire(10.0)
    assert t.counts()['conflicted_stamps'] == 0
    # a context for a stamp already predicted for another stow is refused
    pre(t, 6, 'c')
    t.predicted(6, 'prediction-c')
    late = t.add_pre(6, 'context', ctx('d'), 1.0)
    assert late.kind == 'conflict' and late.stow_ids == ('c', 'd') and 'retracted' in late.message
    assert t.add_pre(6, 'pre_image', 'x', 1.1).kind == 'reject'
    # a conflict while the prediction is queued withdraws it
    pre(t, 8, 'e')
    assert t.wanted(8)
    assert t.add_pre(8, 'pre_masks', 'other', 1.0).kind == 'conflict'
    assert not t.wanted(8) and t.predicted(8, 'late').kind == 'withdrawn'
    # the same stow's context again is a harmless repeat
    pre(t, 12, 'g')
    assert t.add_pre(12, 'context', ctx('g'), 1.0).kind == 'reject' and t.wanted(12)


def test_post_phase_scored_only_against_its_own_stow():
    t = tracker()
    pre(t, 7, 'own')
    t.predicted(7, 'prediction-own')
    notice = t.add_outcome(7, 'other', 'outcome-other', 0.1)
    assert notice.kind == 'notice' and "'other'" in notice.message
    t.add_post(7, 'post_image', 'p', 0.2)
    refused = t.add_post(7, 'post_masks', 'm', 0.2)
    assert refused.kind == 'unscored' and "'other'" in refused.message


def test_post_before_pre_is_held_and_scored_when_predicted():
    t = tracker()
    assert t.add_outcome(9, 'late', 'o', 0.0).kind == 'notice'   # unknown stamp: a notice
    t.add_post(9, 'post_image', 'p', 0.0)
    held = t.add_post(9, 'post_masks', 'm', 0.0)
    assert held.kind == 'held' and 'without a pre-stow prediction at stamp 9' in held.message
    assert t.counts()['held_posts'] == 1
    assert pre(t, 9, 'late', 1.0)[-1].kind == 'predict'
    score = t.predicted(9, 'prediction-late')
    assert score.kind == 'score' and score.parts == {'post_image': 'p', 'post_masks': 'm'}
    # held too long: dropped with a reason
    t.add_post(10, 'post_image', 'p', 0.0)
    t.add_post(10, 'post_masks', 'm', 0.0)
    dropped = t.expire(6.0)
    assert [d.key for d in dropped] == [10] and 'without a pre phase' in dropped[0].reason


def test_failed_predictions_refuse_their_post_phase_and_stores_stay_bounded():
    t = tracker()
    pre(t, 11, 'f')
    t.failed(11)
    t.add_post(11, 'post_image', 'p', 0.0)
    assert t.add_post(11, 'post_masks', 'm', 0.0).kind == 'unscored'
    for key in range(100, 200):
        pre(t, key, f's{key}')
        t.predicted(key, key)
    assert len(t._predicted) <= t.max_kept
    pre(t, 13, 'h')
    t.add_post(13, 'post_image', 'p', 0.0)
    assert t.add_post(13, 'post_masks', 'm', 0.0).kind == 'held'
    assert t.failed(13).kind == 'unscored' and t.counts()['held_posts'] == 0
    assert t.stow_id_at(199) == 's199' and t.stow_id_at(12345) == ''


def test_a_post_phase_waits_briefly_for_its_outcome():
    t = StowTracker(timeout_s=5.0, max_pending=4, outcome_grace_s=1.0)
    pre(t, 20, 'w')
    t.predicted(20, 'prediction-w')
    t.add_post(20, 'post_image', 'p', 0.0)
    assert t.add_post(20, 'post_masks', 'm', 0.0).kind == 'pending'
    assert t.counts()['awaiting_outcome'] == 1 and t.release(0.5) == []
    assert t.add_post(20, 'post_image', 'again', 0.6).kind == 'reject'   # a duplicate
    score = t.add_outcome(20, 'w', 'outcome-w', 0.7)
    assert score.kind == 'score' and score.prediction == 'prediction-w'
    # no outcome at all: released after the grace, scored without it
    pre(t, 21, 'x')
    t.predicted(21, 'prediction-x')
    t.add_post(21, 'post_image', 'p', 0.0)
    t.add_post(21, 'post_masks', 'm', 0.0)
    released = t.release(1.0)
    assert [a.kind for a in released] == ['score'] and t.outcome(21) is None
    # an outcome naming another stow, arriving late, still refuses the score
    pre(t, 22, 'y')
    t.predicted(22, 'prediction-y')
    t.add_post(22, 'post_image', 'p', 0.0)
    t.add_post(22, 'post_masks', 'm', 0.0)
    assert t.add_outcome(22, 'z', 'outcome-z', 0.2).kind == 'unscored'


def test_a_context_refused_at_a_conflicted_stamp_names_its_stow_as_unpredicted():
    """The third stow at a stamp two stows already fought over gets no prediction, and the
    action says so (the node tells that stow why); other refused parts name no stow."""
    t = tracker()
    pre(t, 7, 'a')
    assert t.add_pre(7, 'context', ctx('b'), 0.1).kind == 'conflict'
    late = t.add_pre(7, 'context', ctx('c'), 0.2)
    assert late.kind == 'reject' and late.stow_ids == ('c',) and 'duplicate stamp' in late.message
    image = t.add_pre(7, 'pre_image', 'x', 0.2)
    assert image.kind == 'reject' and image.stow_ids == ()
    again = tracker()
    pre(again, 8, 'a')
    same = again.add_pre(8, 'context', ctx('a'), 0.1)          # the same stow's context twice
    assert same.kind == 'reject' and same.stow_ids == ()


def test_the_optional_parts_a_cell_has_complete_its_pre_phase():
    t = StowTracker(timeout_s=5.0, max_pending=4, optional=('dimensions',))
    assert t.pre_parts == PRE_PARTS + ('dimensions',)
    assert [a.kind for a in pre(t, 1, 'a')] == ['pending'] * 4   # waits for its dimensions
    done = t.add_pre(1, 'dimensions', None, 0.1)   # absent (it failed its checks): filed
    assert done.kind == 'predict' and done.parts['dimensions'] is None
    # a second message of an optional part at a pending stamp is a duplicate stamp
    assert t.add_pre(2, 'dimensions', None, 0.0).kind == 'pending'
    assert t.add_pre(2, 'dimensions', 'again', 0.0).kind == 'conflict'
    # one whose stamp matches no stow is dropped with the incomplete sets
    t.add_pre(3, 'dimensions', 'stray', 0.0)
    dropped = t.expire(10.0)
    assert [(d.key, d.present) for d in dropped] == [(3, ('dimensions',))]
    assert StowTracker(timeout_s=1, max_pending=1, optional=OPTIONAL_PARTS).pre_parts == \
        PRE_PARTS + OPTIONAL_PARTS
    with pytest.raises(ValueError, match='unknown'):
        StowTracker(timeout_s=1, max_pending=1, optional=('outcome',))
