# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node under hostile input: undecodable bytes (on the induct station's optional
topics too, with and without the cell having them), poisoned recordings, backlogs, oversized
work, path-like stow ids, duplicated stamps, implausible items."""

import random
import subprocess
import sys
import time

from forest_interfaces.msg import StowContext, StowOutcome
import numpy as np
import pytest

from forest_model.bag import iter_events
from forest_ros import convert

from .collector import Collector
from .stows import (
    POST,
    PRE,
    STATION,
    StowSender,
    serialized,
    start_foresight,
    stow_messages,
    warnings,
)

BASE = 1_900_000_000_000_000_000   # stamps of this file's stows: far from the sample bags'


@pytest.fixture(scope='module')
def events(sample_test_bag):
    return [e for _, e in zip(range(6), iter_events(sample_test_bag))]


@pytest.fixture
def harness(ros_context, world_checkpoint, tmp_path, request):
    """(start(**params) -> node, collector, sender); every node is stopped afterwards."""
    collector = Collector(ros_context, f'hostile_{request.node.name[:40]}'.replace('-', '_')
                          .replace('[', '_').replace(']', '_'))
    sender = StowSender(collector)
    nodes = []

    def start(**params):
        node = start_foresight(tmp_path, world_checkpoint, name=f'foresight{len(nodes)}',
                               **params)
        nodes.append(node)
        assert node.wait_for_log('ready', timeout=120), node.output()
        assert sender.wait_matched(parts=PRE + POST + STATION), node.output()
        assert collector.wait_for_publishers(('forest/foresight', 'forest/score',
                                              '/diagnostics'), timeout=60), node.output()
        return node

    try:
        yield start, collector, sender
    finally:
        collector.close()
        for node in nodes:
            node.stop()


def _results(collector, stow_id=None, topic='forest/foresight'):
    return [m for m in collector.messages[topic] if stow_id is None or m.stow_id == stow_id]


def _most(collector, key: str) -> int:
    """The largest value of a /diagnostics key seen so far (0 when never seen)."""
    return max((int(kv.value) for array in collector.messages['/diagnostics']
                for status in array.status for kv in status.values if kv.key == key), default=0)


def _call(collector, request, timeout=120.0):
    client = collector.predict_client()
    t0 = time.monotonic()
    answer = collector.call(client, request, timeout)
    return answer, time.monotonic() - t0


def _garbage(events):
    """(part, bytes) of undecodable messages: the five reported variants and more."""
    e = events[0]
    msgs = stow_messages(e, BASE + 999, 'garbage')
    ctx, image = serialized(msgs['context']), serialized(msgs['pre_image'])
    outcome = serialized(msgs['outcome'])
    rng = random.Random(0)
    out = [('context', b'\x00\x01\x00\x00garb'), ('context', ctx[:10]),
           ('context', outcome), ('pre_image', image[:len(image) // 2]),
           ('outcome', bytes(rng.randrange(256) for _ in range(8)))]
    # the induct station's parts cut short (their stamp still readable)
    side, dims = serialized(msgs['induct_side_image']), serialized(msgs['dimensions'])
    out += [('induct_side_image', side[:len(side) // 2]), ('dimensions', dims[:20])]
    for part in ('pre_masks', 'induct_image', 'post_image', 'post_masks', 'outcome', 'context',
                 'pre_image', 'induct_side_image', 'dimensions'):
        out.append((part, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))))
        out.append((part, b'\x00\x01\x00\x00'))   # an encapsulation header and nothing else
    return out


@pytest.mark.parametrize('station', [False, True], ids=['top-only', 'side-and-dimensions'])
def test_undecodable_messages_keep_the_node_serving(harness, events, station):
    """With or without the induct station's optional parts (a cell without them ignores their
    topics; with them, a part that does not decode is filed as absent where its stamp can be
    read, and refused like any other where not)."""
    start, collector, sender = harness
    node = start(induct_side_camera=station, item_dimensions=station)
    garbage = _garbage(events)
    read = [(part, data) for part, data in garbage if station or part not in STATION]
    for part, data in garbage:
        sender.publish(part, data)
    assert collector.spin_until(lambda: len(warnings(node, 'cannot decode')) >= len(read)
                                or not node.running(), 60), node.output()[-3000:]
    assert node.running(), node.output()[-3000:]
    line = warnings(node, 'cannot decode')[0]
    assert '/stow/' in line and 'bytes' in line, line
    # still serving: a valid stow is predicted and scored
    sender.send(events[1], BASE + 1, 'after-garbage', parts=PRE + POST + (
        STATION if station else ()))
    assert collector.spin_until(lambda: _results(collector, 'after-garbage', 'forest/score'),
                                60), node.output()[-3000:]
    assert _results(collector, 'after-garbage')[0].success
    assert collector.spin_until(
        lambda: int(collector.status_value('decode_errors') or 0) >= len(read), 10)
    assert len(warnings(node, 'cannot decode')) == len(read)
    if station:   # the two cut short name their stamp: filed as absent under it
        assert len(warnings(node, f'stamp {BASE + 999}.* filed as absent')) == 2, \
            node.output()[-3000:]
        assert int(collector.status_value('unusable_parts')) == 2
    else:         # never decoded, not an error
        assert collector.spin_until(lambda: int(collector.status_value('ignored') or 0) == len(
            garbage) - len(read), 10), collector.status_value('ignored')


def test_rejected_input_never_poisons_the_recording(harness, events, tmp_path):
    start, collector, sender = harness
    recording = tmp_path / 'recording'
    node = start(record_path=str(recording))
    # a pre image whose step is one byte short of a row: rejected, must not be recorded
    bad = stow_messages(events[0], BASE + 10, 'bad-step')
    bad['pre_image'].step -= 1
    for part in ('context', 'pre_image', 'pre_masks', 'induct_image'):
        sender.publish(part, bad[part])
    for i, event in enumerate(events[1:4]):
        sender.send(event, BASE + 20 + i, f'good-{i}')
    assert collector.spin_until(lambda: len(_results(collector, None, 'forest/score')) >= 3
                                and warnings(node, 'step'), 120), node.output()[-3000:]
    assert node.stop() == 0, node.output()[-3000:]
    recorded = list(iter_events(recording))
    assert [e.stow_id for e in recorded if e.stow_id.startswith('good-')] == [
        'good-0', 'good-1', 'good-2']
    cache = tmp_path / 'cache'
    build = subprocess.run([sys.executable, '-m', 'forest_model.cli', 'build-dataset',
                            str(recording), '--out', str(cache)], capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    assert 'kept: ' in build.stdout


def test_service_calls_do_not_wait_behind_a_topic_backlog(harness, events):
    start, collector, sender = harness
    # slow topic predictions (50 steps x 16 samples) and a bounded backlog of 8
    node = start(steps=50, samples=16, max_backlog=8)
    for i in range(30):
        sender.send(events[i % len(events)], BASE + 100 + i, f'backlog-{i}',
                    parts=('context', 'pre_image', 'pre_masks', 'induct_image'))
    # the first topic prediction is out: the rest of the stows wait in the node's queue
    assert collector.spin_until(lambda: _results(collector, 'backlog-0'), 60), \
        node.output()[-3000:]
    request = convert.predict_request(events[0], [events[0].intent] * 2, steps=2, samples=1)
    response, seconds = _call(collector, request)
    print(f'\nPredictStow behind the backlog: {seconds:.2f} s')
    assert response.success, response.message
    assert seconds < 8.0, f'PredictStow took {seconds:.1f} s behind the backlog'
    assert collector.spin_until(lambda: _most(collector, 'backlog') >= 2, 10), \
        node.output()[-3000:]
    # a legal but too expensive request is refused at once, naming the limit
    heavy = convert.predict_request(events[0], [events[0].intent] * 2, steps=1000, samples=16)
    response, seconds = _call(collector, heavy)
    assert not response.success and 'max_work' in response.message, response.message
    assert '32000' in response.message, response.message
    assert seconds < 8.0
    # the backlog is bounded: the oldest topic stows were dropped with a warning
    assert collector.spin_until(lambda: warnings(node, 'backlog full'), 30), node.output()[-2000:]
    assert warnings(node, r"backlog full.*stow 'backlog-\d+'")
    assert _most(collector, 'backlog') <= 8
    assert node.running()


def test_output_size_is_bounded(harness, events):
    start, collector, sender = harness
    node = start(max_image_pixels=20000)
    e = events[0]
    big = convert.predict_request(e, [e.intent], steps=1, samples=1)
    big.pre_image = convert.array_to_image(np.zeros((150, 150, 3), np.uint8), 'rgb8')
    big.pre_masks = convert.array_to_image(np.zeros((150, 150), np.uint16), 'mono16')
    response, _ = _call(collector, big)
    assert not response.success and 'max_image_pixels' in response.message, response.message
    assert '22500' in response.message, response.message
    # a topic stow with an oversized induct image: a warning and a failed result
    msgs = stow_messages(e, BASE + 200, 'big-induct')
    msgs['induct_image'] = convert.array_to_image(np.zeros((200, 200, 3), np.uint8), 'rgb8',
                                                  msgs['pre_image'].header)
    for part in ('context', 'pre_image', 'pre_masks', 'induct_image'):
        sender.publish(part, msgs[part])
    assert collector.spin_until(lambda: warnings(node, 'big-induct.*max_image_pixels'), 30), \
        node.output()[-3000:]
    assert not any(r.success for r in _results(collector, 'big-induct'))
    assert node.running()


def test_stow_id_never_names_a_path(harness, events, tmp_path):
    start, collector, sender = harness
    overlays = tmp_path / 'run' / 'overlays'
    node = start(overlay_dir=str(overlays))
    ids = ['../escaped', str(tmp_path / 'absolute' / 'x'), 'a/b/c', 'L' * 300,
           'ünïcødé/✓ stow', 'plain-id']
    for i, stow_id in enumerate(ids):
        sender.send(events[i % len(events)], BASE + 300 + i, stow_id,
                    parts=('context', 'pre_image', 'pre_masks', 'induct_image'))
    assert collector.spin_until(lambda: len(_results(collector)) >= len(ids), 60), \
        node.output()[-3000:]
    assert all(r.success for r in _results(collector)), [r.message for r in _results(collector)]
    # each overlay file is written after its result is published
    collector.spin_until(lambda: len(list(overlays.rglob('*'))) >= len(ids), 30)
    files = sorted(overlays.rglob('*'))
    assert all(f.parent == overlays and f.suffix == '.png' for f in files), files
    assert len(files) == len(ids), files
    assert all(len(f.name) <= 100 for f in files), files
    assert not (tmp_path / 'run' / 'escaped.png').exists()
    assert not (tmp_path / 'absolute').exists()
    assert node.running()


def test_duplicate_stamps_are_not_joined(harness, events):
    start, collector, sender = harness
    node = start()
    stamp = BASE + 400
    # two stows of the same images (a pair of parts from either one is a consistent stow, so
    # only the stamp can refuse them)
    a, b = stow_messages(events[0], stamp, 'dup-a'), stow_messages(events[0], stamp, 'dup-b')
    for part, msgs in (('context', a), ('pre_image', b), ('context', b), ('pre_masks', a),
                       ('induct_image', b), ('pre_image', a), ('pre_masks', b),
                       ('induct_image', a)):
        sender.publish(part, msgs[part])
    # the executor takes the topics in any order: the duplicate shows either before the first
    # set is complete (both refused) or after (both refused, the first prediction retracted)
    # (the warning names the duplicate first or last, by the order the parts came in)
    assert collector.spin_until(lambda: warnings(
        node, f'duplicate.*{stamp}.*dup-b|{stamp}.*dup-b.*duplicate'), 30), \
        node.output()[-3000:]
    # a later valid stow passes: the node processed everything before it
    sender.send(events[2], BASE + 401, 'after-dup', parts=('context', 'pre_image', 'pre_masks',
                                                            'induct_image'))
    assert collector.spin_until(lambda: _results(collector, 'after-dup'), 60)
    for stow_id in ('dup-a', 'dup-b'):
        results = _results(collector, stow_id)
        assert results and not results[-1].success, [(r.success, r.message) for r in results]
        assert 'duplicate stamp' in results[-1].message

    # a post phase is scored only against the prediction of its own stow (a successful stow:
    # a failed one is not scored at all)
    own, scored = BASE + 402, next(e for e in events[3:] if e.success)
    sender.send(scored, own, 'own', parts=('context', 'pre_image', 'pre_masks',
                                           'induct_image'))
    assert collector.spin_until(lambda: _results(collector, 'own'), 60)
    other = stow_messages(scored, own, 'someone-else')
    sender.publish('outcome', other['outcome'])
    assert collector.spin_until(lambda: int(collector.status_value('outcomes') or 0) >= 1, 30)
    sender.publish('post_image', other['post_image'])
    sender.publish('post_masks', other['post_masks'])
    assert collector.spin_until(lambda: _results(collector, None, 'forest/score'), 60), \
        node.output()[-3000:]
    score = _results(collector, None, 'forest/score')[0]
    assert not score.success and 'someone-else' in score.message, score.message
    assert warnings(node, f'someone-else.*{own}|{own}.*someone-else'), node.output()[-2000:]
    assert node.running()


def test_post_before_pre_is_scored_and_unknown_outcomes_warned(harness, events):
    start, collector, sender = harness
    node = start()
    stamp = BASE + 500
    sender.send(events[0], stamp, 'late-pre', parts=('outcome', 'post_image', 'post_masks'))
    assert collector.spin_until(lambda: warnings(node, f'{stamp}.*held'), 30), \
        node.output()[-3000:]
    sender.send(events[0], stamp, 'late-pre', parts=('context', 'pre_image', 'pre_masks',
                                                     'induct_image'))
    assert collector.spin_until(lambda: _results(collector, 'late-pre', 'forest/score'), 60), \
        node.output()[-3000:]
    assert _results(collector, 'late-pre', 'forest/score')[0].success
    # an outcome nobody announced is warned about, naming its stamp and stow id
    sender.publish('outcome', StowOutcome(header=stow_messages(events[0], stamp + 1, 'x')[
        'context'].header, stow_id='nobody'))
    assert collector.spin_until(lambda: warnings(node, f'outcome.*nobody.*{stamp + 1}|'
                                                       f'outcome.*{stamp + 1}.*nobody'), 30), \
        node.output()[-3000:]


def test_implausible_items_are_rejected(harness, events):
    start, collector, sender = harness
    node = start()
    e = events[0]
    tiny_bin = convert.predict_request(e, [e.intent], steps=1, samples=1)
    tiny_bin.bin_width_m, tiny_bin.bin_height_m = 0.02, 0.02
    response, _ = _call(collector, tiny_bin)
    assert not response.success and 'larger than the bin' in response.message, response.message
    noise = convert.predict_request(e, [e.intent], steps=1, samples=1)
    rng = np.random.default_rng(0)
    noise.induct_image = convert.array_to_image(
        rng.integers(0, 256, (120, 120, 3), dtype=np.uint8), 'rgb8')
    response, _ = _call(collector, noise)
    assert not response.success and 'induct_image' in response.message, response.message
    # the same on the topics: a warning naming the stamp and the stow id
    msgs = stow_messages(e, BASE + 600, 'noise-induct')
    msgs['induct_image'] = noise.induct_image
    msgs['induct_image'].header = msgs['context'].header
    for part in ('context', 'pre_image', 'pre_masks', 'induct_image'):
        sender.publish(part, msgs[part])
    assert collector.spin_until(lambda: warnings(node, f'{BASE + 600}.*noise-induct'), 60), \
        node.output()[-3000:]
    assert not any(r.success for r in _results(collector, 'noise-induct'))
    assert node.running()


def test_context_type_confusion_is_rejected(harness, events):
    """A StowOutcome serialized onto stow/context must not become a stow."""
    start, collector, sender = harness
    node = start()
    outcome = StowOutcome(header=stow_messages(events[0], BASE + 700, 'x')['context'].header,
                          stow_id='confused')
    sender.publish('context', serialized(outcome))
    sender.publish('context', serialized(StowContext()))   # empty stow id: rejected
    assert collector.spin_until(lambda: len(warnings(node, '/stow/context')) >= 2, 30), \
        node.output()[-3000:]
    assert node.running()
