# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""planner_node answers every stow within its deadline, also when foresight_node dies."""

import os
import signal
import time

import pytest

from forest_model.bag import iter_events
from forest_model.launch import NodeProcess, local_ros_env

from .collector import Collector
from .stows import PRE, StowSender, start_foresight

DEADLINE_S = 3.0
BASE = 1_950_000_000_000_000_000


@pytest.fixture(scope='module')
def events(sample_test_bag):
    return [e for _, e in zip(range(4), iter_events(sample_test_bag))]


def test_every_stow_gets_a_choice_within_its_deadline_when_foresight_dies(
        ros_context, world_checkpoint, events, tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    collector = Collector(ros_context, 'planner_fault_sender')
    sender = StowSender(collector)
    foresight = start_foresight(tmp_path, world_checkpoint)
    planner = NodeProcess('planner_node', {'steps': 1, 'samples': 1, 'deadline_s': DEADLINE_S},
                          env=env, log_path=tmp_path / 'planner.log')
    try:
        assert foresight.wait_for_log('ready', timeout=120), foresight.output()
        assert sender.wait_matched(subscribers=2, timeout=60, parts=PRE), planner.output()
        assert collector.wait_for_publishers(('planner/choice',), timeout=60)
        sent: dict[str, float] = {}
        answered: dict[str, float] = {}

        def choices():
            for msg in collector.messages['planner/choice']:
                answered.setdefault(msg.stow_id, time.monotonic())
            return answered

        def send(i):
            stow_id = f'plan-{i}'
            sender.send(events[i % len(events)], BASE + i, stow_id, parts=PRE)
            sent[stow_id] = time.monotonic()
            return stow_id

        # a first stow warms the server up (its first prediction pays torch's start-up, which
        # on a loaded 2-core machine can pass the deadline); it must be answered, not succeed
        warm = send(99)
        assert collector.spin_until(lambda: warm in choices(), 60), planner.output()
        # while the server is up: each stow answered with a choice
        for i in range(3):
            stow_id = send(i)
            assert collector.spin_until(lambda stow_id=stow_id: stow_id in choices(), 60), \
                planner.output()
        # kill the server while a call is in flight, then keep sending
        stow_id = send(3)
        foresight.stop(signal.SIGKILL)
        for i in range(4, 10):
            collector.spin_until(lambda: False, 0.5)   # stows arrive at 2 per second
            send(i)
        assert collector.spin_until(lambda: set(sent) <= set(choices()),
                                    DEADLINE_S + 2), planner.output()[-3000:]
        by_id = {m.stow_id: m for m in collector.messages['planner/choice']}
        assert all(by_id[f'plan-{i}'].success for i in range(3))
        failed = [by_id[f'plan-{i}'] for i in range(3, 10)]
        assert not any(m.success for m in failed)
        # By the planner's own clock, from the stow being complete: the deadline, its 0.1 s
        # check, and one DDS write to the server that just died, which can block about 1 s.
        waited = {m.stow_id: float(m.message.split('(answered ')[1].split(' s after')[0])
                  for m in failed}
        # By the sender's clock: the same, plus the way to the planner, which the sender's own
        # writes to the dead server's topics can hold up for about 1 s as well.
        delays = {s: answered[s] - sent[s] for s in sent if s != warm and s >= 'plan-3'}
        print(f'\nafter the kill, planner/choice (s): stow complete -> answer {waited}, '
              f'sent -> answer { {s: round(d, 2) for s, d in delays.items()} }')
        log = planner.output()[-3000:]
        late = {s: w for s, w in waited.items() if w > DEADLINE_S + 1}
        assert not late, f"answered after deadline + 1 s by the planner's clock: {late}\n{log}"
        late = {s: d for s, d in delays.items() if d > DEADLINE_S + 2.5}
        assert not late, f"answered after deadline + 2.5 s by the sender's clock: {late}\n{log}"
        assert planner.running()
    finally:
        collector.close()
        foresight.stop()
        rc = planner.stop()
    assert rc == 0, planner.output()[-2000:]
