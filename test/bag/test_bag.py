# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Bag IO: round trip, mcap interop, raw copy, crash (SIGKILL) recovery."""

import os
import signal
import subprocess
import sys

from bag_edits import write_altered
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

from forest_model.bag import TOPICS, BagWriter, bag_info, iter_events, iter_raw, mcap_file, recover
from forest_model.bag.schema import event_to_messages
from forest_model.cli import main
from forest_model.sim import SimConfig, generate_events


@pytest.fixture(scope='module')
def events():
    return list(generate_events(6, 42, config=SimConfig(height_px=48), progress=False))


def _same(a, b):
    for f in ('stow_id', 'bin_id', 'stamp_ns', 'intent', 'props', 'bin_width_m',
              'bin_height_m', 'success', 'lo_before_m', 'lo_after_m'):
        assert getattr(a, f) == getattr(b, f), f
    for f in ('pre_rgb', 'post_rgb', 'induct_rgb', 'pre_labels', 'post_labels',
              'induct_side_rgb'):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        assert x is None or (x.dtype == y.dtype and np.array_equal(x, y)), f
    assert a.dimensions == b.dimensions  # exact: float32 values written and read back
    assert np.array_equal(a.ground_truth.post_label_of_pre, b.ground_truth.post_label_of_pre)
    assert a.ground_truth.new_item_post_label == b.ground_truth.new_item_post_label


def test_round_trip(events, tmp_path):
    with BagWriter(tmp_path / 'b') as w:
        for e in events:
            w.write_event(e)
    back = list(iter_events(tmp_path / 'b'))
    assert len(back) == len(events)
    for a, b in zip(events, back):
        _same(a, b)
    info = bag_info(tmp_path / 'b')
    assert info.events == len(events) and not info.recovered
    # /stow/branch is written only for branched stows (forest sim --branches); the pymunk
    # world's items have no catalogue record (no depth)
    assert set(info.topics) == {t.name for t in TOPICS.values() if t.event} - {
        '/stow/branch', '/stow/induct/dimensions'}
    times = [t for *_, t in iter_raw(tmp_path / 'b')]
    assert times == sorted(times)


def test_mcap_interop(events, tmp_path):
    with BagWriter(tmp_path / 'b') as w:
        for e in events:
            w.write_event(e)
    seen = {}
    with open(mcap_file(tmp_path / 'b'), 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, []).append((message.log_time, msg))
    ctx = [m for _, m in seen['/stow/context']]
    assert [c.stow_id for c in ctx] == [e.stow_id for e in events]
    for e, c, (_, img), (t_out, out) in zip(events, ctx, seen['/stow/post/masks'],
                                            seen['/stow/outcome']):
        assert list(np.float32(c.intent.placement_box)) == list(np.float32(
            e.intent.placement_box))
        assert c.header.stamp.sec * 10**9 + c.header.stamp.nanosec == e.stamp_ns
        lab = np.frombuffer(bytes(img.data), '<u2').reshape(img.height, img.width)
        assert img.encoding == 'mono16' and np.array_equal(lab, e.post_labels)
        assert out.success == e.success and np.float32(out.lo_after_m) == e.lo_after_m
        assert t_out > e.stamp_ns


def test_write_raw_and_partial_events(events, tmp_path):
    with BagWriter(tmp_path / 'a') as w:
        for e in events:
            w.write_event(e)
    with BagWriter(tmp_path / 'c') as w:
        for topic, msgtype, data, t in iter_raw(tmp_path / 'a'):
            if not (topic in ('/stow/post/image', '/stow/outcome') and t > events[-1].stamp_ns):
                w.write_raw(topic, msgtype, data, t)
    back = list(iter_events(tmp_path / 'c'))
    assert len(back) == len(events)
    assert back[-1].post_rgb is None and back[-1].stow_id == events[-1].stow_id
    _same(back[0], events[0])


_WRITER = """
import sys, time
from forest_model.bag import BagWriter
from forest_model.sim import generate_events, SimConfig
evs = list(generate_events(4, 42, config=SimConfig(height_px=48), progress=False))
w = BagWriter(sys.argv[1])
for e in evs[:3]:
    w.write_event(e)
w.flush()
w.write_event(evs[3])  # not flushed: may be lost
print('flushed', flush=True)
time.sleep(60)
"""


def test_sigkill_recovery(events, tmp_path):
    bag = tmp_path / 'k'
    proc = subprocess.Popen([sys.executable, '-c', _WRITER, str(bag)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == 'flushed'
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    assert not (bag / 'metadata.yaml').exists()
    back = list(iter_events(bag))
    assert len(back) >= 3
    for a, b in zip(events[:3], back[:3]):
        _same(a, b)
    assert bag_info(bag).recovered
    n = recover(bag, tmp_path / 'fixed')
    assert n == bag_info(tmp_path / 'fixed').message_count
    assert [e.stow_id for e in iter_events(tmp_path / 'fixed')][:3] == [
        e.stow_id for e in events[:3]]


def test_bad_messages_are_skipped_and_reported_not_fatal(events, tmp_path):
    """An undecodable message, or an image whose step does not fit, costs only itself."""
    from forest_model.bag import forest_typestore

    store = forest_typestore()
    bag = tmp_path / 'poisoned'
    with BagWriter(bag) as writer:
        for i, event in enumerate(events[:4]):
            for topic, msgtype, msg, log_time in event_to_messages(store, event):
                data = store.serialize_cdr(msg, msgtype)
                if i == 1 and topic == TOPICS['pre_image'].name:
                    msg.step -= 1     # decodes, but its rows do not fit the data
                    data = store.serialize_cdr(msg, msgtype)
                writer.write_raw(topic, msgtype, data, log_time)
            if i == 2:   # garbage on a schema topic and a cut message
                writer.write_raw(TOPICS['context'].name, TOPICS['context'].msgtype,
                                 b'\x00\x01\x00\x00garb', event.stamp_ns + 1)
                writer.write_raw(TOPICS['outcome'].name, TOPICS['outcome'].msgtype,
                                 bytes(8), event.stamp_ns + 2)
    skipped = []
    back = list(iter_events(bag, skipped=skipped))
    assert [e.stow_id for e in back] == [events[i].stow_id for i in (0, 2, 3)]
    reasons = [str(s) for s in skipped]
    assert any('/stow/pre/image' in r and 'step' in r and str(events[1].stamp_ns) in r
               for r in reasons), reasons
    assert any('/stow/context' in r and 'cannot decode' in r for r in reasons), reasons
    assert any('event not usable' in r for r in reasons), reasons     # the one without image
    fixed_skips = []
    n = recover(bag, tmp_path / 'fixed', skipped=fixed_skips)
    assert len(fixed_skips) == 3 and n == bag_info(tmp_path / 'fixed').message_count
    again = []
    assert len(list(iter_events(tmp_path / 'fixed', skipped=again))) == 3
    assert [str(s) for s in again] == [s for s in reasons if 'event not usable' in s]
    out = subprocess.run([sys.executable, '-m', 'forest_model.cli', 'build-dataset', str(bag),
                          '--out', str(tmp_path / 'cache')], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'skipped: 4' in out.stdout, out.stdout


def test_an_out_of_range_placement_box_costs_only_its_event(events, tmp_path):
    """A stow whose StowContext has a placement box outside [0, 1] (another world's
    conventions) is skipped and reported; the rest of the bag reads, builds and evaluates."""
    def alter(i, topic, msg):
        if i == 2 and topic == TOPICS['context'].name:
            msg.intent.placement_box[2] = 1.3

    bag = write_altered(tmp_path / 'odd', events, alter)
    skipped = []
    back = list(iter_events(bag, skipped=skipped))
    assert [e.stow_id for e in back] == [e.stow_id for i, e in enumerate(events) if i != 2]
    assert len(skipped) == 1 and 'placement_box' in str(skipped[0])
    assert main(['eval', '--bags', str(bag), '--out', str(tmp_path / 'eval'), '--no-dlo',
                 '--qualitative', '0']) == 0


def test_pod_stows_round_trip_beside_events(events, tmp_path):
    from forest_model.bag import iter_pod_stows
    from forest_model.bag.schema import PodBin, PodStowRecord

    e = events[0]
    pod = PodStowRecord('pod-s', 'pod-1', e.stamp_ns + 1, e.induct_rgb, e.props,
                        [PodBin('b0', e.pre_rgb, e.pre_labels, e.bin_width_m, e.bin_height_m)])
    with BagWriter(tmp_path / 'b') as w:
        for ev in events:
            w.write_event(ev)
        w.write_pod_stow(pod)
    assert len(list(iter_events(tmp_path / 'b'))) == len(events)   # events read unchanged
    back = list(iter_pod_stows(tmp_path / 'b'))
    assert [p.stow_id for p in back] == ['pod-s'] and back[0].stamp_ns == pod.stamp_ns
    assert np.array_equal(back[0].bins[0].pre_labels, e.pre_labels)
    assert np.array_equal(back[0].induct_rgb, e.induct_rgb) and back[0].props == e.props
    info = bag_info(tmp_path / 'b')
    assert info.events == len(events) and info.pod_stows == 1
