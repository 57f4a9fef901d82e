# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A flood of undecodable and malformed messages on every topic, mixed with valid stows:
the node stays up, predicts and scores every valid stow, and its recording trains."""

import math
import os
import random
import subprocess
import sys
import time

from forest_interfaces.msg import StowIntent
import numpy as np

from forest_model.bag import iter_events

from .collector import Collector
from .stows import TOPIC_TYPES, StowSender, serialized, start_foresight, stow_messages

VALID = int(os.environ.get('FOREST_FLOOD_STOWS', '100'))
BAD = int(os.environ.get('FOREST_FLOOD_BAD', '1000'))
IN_FLIGHT = 6     # valid stows sent ahead of their scores (flow control, not a sleep)
BASE = 1_980_000_000_000_000_000


def _bad_messages(events, count: int, rng: random.Random):
    """count (part, bytes or message) of undecodable and malformed messages.

    No empty payloads: Fast DDS 2.14 never delivers a zero-length serialized sample across
    processes, and the reliable writer that sent one delivers nothing after it (the stall is
    that writer's own: other writers on the topic still get through), so the node never sees
    it and the test's own later stows would be lost with it.
    """
    e = events[0]
    parts = list(TOPIC_TYPES)
    out = []
    for i in range(count):
        part = parts[i % len(parts)]
        stamp = BASE + 10**12 + i
        msgs = stow_messages(e, stamp, f'bad-{i}')
        kind = i // len(parts) % 5
        if kind == 0:      # random bytes
            out.append((part, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))))
        elif kind == 1:    # a valid message cut short
            data = serialized(msgs[part])
            out.append((part, data[:rng.randrange(1, max(2, len(data) // 2))]))
        elif kind == 2:    # another topic's message
            other = 'outcome' if part != 'outcome' else 'pre_image'
            out.append((part, serialized(msgs[other])))
        elif part == 'context' or part == 'outcome':   # decodes, invalid content
            msg = msgs['context']
            msg.intent = StowIntent(mode=7 if kind == 3 else 0,
                                    placement_box=[math.nan, 0.1, 0.2, 1.0])
            out.append(('context', msg))
        else:              # an image with a short step or the wrong encoding
            msg = msgs[part]
            if kind == 3:
                msg.step -= 1
            else:
                msg.encoding = '32FC3'
            out.append((part, msg))
    rng.shuffle(out)
    return out


def test_flood_of_bad_messages_loses_no_valid_stow(ros_context, world_checkpoint,
                                                   sample_test_bag, tmp_path):
    events = [e for _, e in zip(range(20), iter_events(sample_test_bag))]
    rng = random.Random(15)
    bad = _bad_messages(events, BAD, rng)
    recording = tmp_path / 'recording'
    collector = Collector(ros_context, 'flood_sender')
    sender = StowSender(collector, depth=2000)
    node = start_foresight(tmp_path, world_checkpoint, record_path=str(recording),
                           sync_timeout_s=60.0, max_backlog=1000)
    t0 = time.monotonic()
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        assert sender.wait_matched(), node.output()
        assert collector.wait_for_publishers(('forest/foresight', 'forest/score'), timeout=60)
        scores = collector.messages['forest/score']
        per_stow = math.ceil(len(bad) / VALID)
        for i in range(VALID):
            for part, msg in bad[i * per_stow:(i + 1) * per_stow]:
                sender.publish(part, msg)
            e = events[i % len(events)]
            sender.send(e, BASE + i * 1000, f'flood-{i}')
            assert collector.spin_until(lambda i=i: len(scores) >= i + 1 - IN_FLIGHT
                                        or not node.running(), 120), node.output()[-3000:]
            assert node.running(), node.output()[-3000:]
        assert collector.spin_until(lambda: len(scores) >= VALID, 120), node.output()[-3000:]
        seconds = time.monotonic() - t0
        predicted = {r.stow_id for r in collector.messages['forest/foresight'] if r.success}
        assert {f'flood-{i}' for i in range(VALID)} <= predicted
        assert {s.stow_id for s in scores} >= {f'flood-{i}' for i in range(VALID)}
        assert sum(s.success for s in scores) >= VALID * 0.9, [s.message for s in scores
                                                                if not s.success][:5]
        assert node.running()
        assert collector.spin_until(
            lambda: int(collector.status_value('rejected') or 0) >= len(bad), 30), \
            (collector.status_value('rejected'), len(bad))
    finally:
        collector.close()
        rc = node.stop()
    assert rc == 0, node.output()[-3000:]
    print(f'\nflood: {len(bad)} bad messages + {VALID} valid stows in {seconds:.1f} s, '
          f'load {os.getloadavg()}')
    recorded = [e for e in iter_events(recording) if e.stow_id.startswith('flood-')]
    assert len(recorded) == VALID
    assert np.array_equal(recorded[0].pre_labels, events[0].pre_labels)
    build = subprocess.run([sys.executable, '-m', 'forest_model.cli', 'build-dataset',
                            str(recording), '--out', str(tmp_path / 'cache')],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    kept = int(build.stdout.split('kept:')[1].split()[0])
    assert kept >= VALID // 2, build.stdout
