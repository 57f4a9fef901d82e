# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""TopicServing carries out the tracker's actions and hands the results to its sink as plain
data (no ROS, no model: a stand-in policy)."""

from types import SimpleNamespace

import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.online.policy import Answer, SelfScored
from forest_model.online.serving import Failure, Filed, Prediction, Score, TopicServing, Unscored

PRE = ('context', 'pre_image', 'pre_masks', 'induct_image')
POST = ('post_image', 'post_masks')
SAMPLING = SimpleNamespace(steps=2, samples=1, seed=0)


class Engine:
    name = 'stand-in'

    def __init__(self):
        self.saved = []

    def overlay(self, query, result):
        return np.zeros((2, 2, 3), np.uint8)

    def save_overlay(self, path, overlay):
        self.saved.append(path)


class Policy:
    def __init__(self, fail: bool = False):
        self.engine, self.fail = Engine(), fail
        self.item_source, self.item_warnings = 'top', ()
        self.queries = []

    def check_work(self, k, samples, steps):
        pass

    def sampling(self, **values):
        return values

    def answer(self, query, intents, sampling, *, always_forest=False):
        if self.fail:
            raise InvalidInputError('induct_image: no item')
        result = SimpleNamespace(latency_ms=3.0, dlo_m=0.05, item_source=self.item_source,
                                 item_warnings=self.item_warnings)
        return [Answer(result, result)]

    def self_score(self, query, intent, forest, post_rgb, post_labels, dlo_m=None):
        return SelfScored(SimpleNamespace(n_iou=0.5), forest.dlo_m - dlo_m)


class Sink:
    def __init__(self):
        self.got = []

    def __getattr__(self, name):
        return lambda item: self.got.append((name, item))


def serving(policy=None, max_backlog=8, optional=()):
    sink = Sink()
    return TopicServing(policy or Policy(), sink, query_of=lambda parts: (parts, 'intent'),
                        timeout_s=5.0, max_pending=4, max_backlog=max_backlog,
                        optional=optional), sink


def file_pre(s, key, stow_id):
    for part in PRE:
        value = SimpleNamespace(stow_id=stow_id) if part == 'context' else f'{part}-{key}'
        s.add_part(key, part, Filed(value, b'raw', 1), 0.0)


def kinds(sink):
    return [name for name, _ in sink.got]


def test_a_stow_is_predicted_then_scored():
    s, sink = serving()
    file_pre(s, 1, 'a')
    assert sink.got == [] and len(s.backlog) == 1
    s.run(s.next_job(), sampling=SAMPLING, overlay_dir='/tmp/overlays')
    assert kinds(sink) == ['record', 'prediction']
    prediction = sink.got[1][1]
    assert isinstance(prediction, Prediction) and prediction.context.stow_id == 'a'
    assert s.policy.engine.saved and s.policy.engine.saved[0].name.endswith('_a.png')
    s.add_outcome(1, 'a', SimpleNamespace(lo_before_m=0.10, lo_after_m=0.12), 0.1)
    for part in POST:
        s.add_part(1, part, Filed(f'{part}-1'), 0.2)
    s.run(s.next_job(), sampling=SAMPLING)
    assert kinds(sink)[2:] == ['record', 'score']
    score = sink.got[-1][1]
    assert isinstance(score, Score) and score.scored.error is None
    assert np.isclose(score.scored.dlo_error_m, 0.03)
    counts = s.counts.snapshot()
    assert (counts['events'], counts['predictions'], counts['scores'], counts['errors']) == (
        1, 1, 1, 0)
    assert s.status()['backlog'] == '0'


def test_a_failed_prediction_is_told_and_its_held_post_phase_unscored():
    s, sink = serving(Policy(fail=True))
    file_pre(s, 2, 'b')
    for part in POST:   # complete before its prediction: held for it
        s.add_part(2, part, Filed(part), 0.1)
    assert kinds(sink) == ['warning']
    s.run(s.next_job(), sampling=SAMPLING)
    failure = next(item for name, item in sink.got if name == 'failure')
    assert failure == Failure(2, 'b', 'induct_image: no item', failure.context, record=True)
    unscored = next(item for name, item in sink.got if name == 'unscored')
    assert isinstance(unscored, Unscored) and unscored.stow_id == 'b'
    assert 'failed' in unscored.reason
    assert s.counts['errors'] == 3 and s.counts['rejected'] == 1 and s.counts['notices'] == 1


def test_duplicate_stamps_fail_both_stows_without_predicting():
    s, sink = serving()
    s.add_part(3, 'context', Filed(SimpleNamespace(stow_id='c')), 0.0)
    s.add_part(3, 'context', Filed(SimpleNamespace(stow_id='d')), 0.0)
    failures = [item for name, item in sink.got if name == 'failure']
    assert [f.stow_id for f in failures] == ['c', 'd']
    assert all('duplicate stamp' in f.reason and f.context is None for f in failures)
    assert len(s.backlog) == 0 and s.counts['rejected'] == 1


def test_a_full_backlog_drops_the_oldest_and_says_why():
    s, sink = serving(max_backlog=1)
    file_pre(s, 4, 'e')
    file_pre(s, 5, 'f')
    warning = next(item for name, item in sink.got if name == 'warning')
    assert 'backlog full' in warning and "stow 'e'" in warning
    failure = next(item for name, item in sink.got if name == 'failure')
    assert failure.stow_id == 'e' and failure.record
    assert s.counts['backlog_dropped'] == 1
    assert s.next_job().key == 5


def test_refused_parts_and_timeouts_are_warned():
    s, sink = serving()
    s.add_part(6, 'context', Filed(SimpleNamespace(stow_id='g')), 0.0)
    s.refuse(6, '/stow/pre/image', '', 'step too small')
    assert sink.got[-1] == ('warning', "/stow/pre/image at stamp 6 (stow 'g'): step too small")
    s.tick(10.0)
    assert 'dropped incomplete stow' in sink.got[-1][1] and s.counts['dropped'] == 1
    s.close()
    assert s.next_job() is None


def test_the_induct_stations_parts_are_waited_for_only_where_the_cell_has_them():
    s, sink = serving()
    assert not s.takes('induct_side_image') and not s.takes('dimensions')
    assert not s.takes('induct_side_image')
    assert s.counts['ignored'] == 3 and s.counts['errors'] == 0
    assert [name for name, _ in sink.got] == ['info', 'info']   # once per part
    assert s.takes('pre_image') and s.takes('post_image')
    file_pre(s, 1, 'a')   # complete without them
    assert len(s.backlog) == 1

    s, sink = serving(optional=('induct_side_image',))
    assert s.takes('induct_side_image') and not s.takes('dimensions')
    file_pre(s, 2, 'b')
    assert len(s.backlog) == 0   # waits for its side image
    s.add_part(2, 'induct_side_image', Filed('side-2', b'raw', 1), 0.0)
    job = s.next_job()
    assert job.parts['induct_side_image'].value == 'side-2'


def test_an_unusable_optional_part_costs_only_itself():
    s, sink = serving(optional=('induct_side_image', 'dimensions'))
    file_pre(s, 3, 'c')
    s.undecodable('induct_side_image', 3, '/stow/induct/side_image: cannot decode 9 bytes')
    s.refuse(3, '/stow/induct/dimensions', '', 'dimensions.length_m: got nan', 'dimensions')
    warnings = [item for name, item in sink.got if name == 'warning']
    assert len(warnings) == 2
    assert warnings[0].startswith('/stow/induct/side_image: cannot decode 9 bytes; '
                                  "induct_side_image at stamp 3 (stow 'c') filed as absent")
    assert 'dimensions.length_m: got nan' in warnings[1] and 'goes on without it' in warnings[1]
    counts = s.counts.snapshot()
    assert (counts['unusable_parts'], counts['decode_errors'], counts['errors'],
            counts['rejected']) == (2, 1, 2, 0)
    job = s.next_job()   # complete: the absent parts are filed as None, and no raw bytes
    assert job.parts['induct_side_image'] == Filed(None) == job.parts['dimensions']
    # an undecodable one whose stamp cannot be read cannot be filed: refused as any other
    s.undecodable('induct_side_image', None, 'x: cannot decode 3 bytes')
    assert s.counts['rejected'] == 1 and s.counts['unusable_parts'] == 2
    # a required part is refused as before
    s.undecodable('pre_image', 4, 'y: cannot decode')
    assert s.counts['rejected'] == 2 and s.status()['pending_sets'] == '0'


def test_a_prediction_from_a_lesser_view_is_warned_and_counted():
    policy = Policy()
    policy.item_warnings = ('induct_side_image: no item found; the top view is used',)
    s, sink = serving(policy)
    file_pre(s, 5, 'd')
    s.run(s.next_job(), sampling=SAMPLING)
    warning = next(item for name, item in sink.got if name == 'warning')
    assert warning == ("stamp 5 (stow 'd'): item read from the top view: induct_side_image: "
                       'no item found; the top view is used')
    assert s.counts['item_fallbacks'] == 1 and s.counts['errors'] == 0
    assert any(name == 'prediction' for name, _ in sink.got)
