# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The foresight node's recording survives SIGTERM (closed cleanly) and SIGKILL (flushed)."""

import os
import signal

import pytest

from forest_model.bag import iter_raw
from forest_model.launch import NodeProcess, local_ros_env

from .collector import Collector

EVENTS = 3


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGKILL], ids=['sigterm', 'sigkill'])
def test_recording_readable_after_signal(sig, ros_context, world_checkpoint, sample_test_bag,
                                         tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    recording = tmp_path / 'recording'
    collector = Collector(ros_context, f'recording_test_{sig.name.lower()}')
    node = NodeProcess('foresight_node', {'model_path': str(world_checkpoint), 'steps': 2,
                                          'record_path': str(recording)},
                       env=env, log_path=tmp_path / 'foresight.log')
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        # forest/score is volatile: a score published before this subscription is matched is
        # lost to the test (the node still records it).
        assert collector.wait_for_publishers(('forest/score',), timeout=60), node.output()
        replay = NodeProcess('bag_replay', {'bag': str(sample_test_bag), 'rate': 2.0,
                                            'max_events': EVENTS}, env=env,
                             log_path=tmp_path / 'replay.log')
        assert collector.spin_until(lambda: len(collector.messages['forest/score']) >= EVENTS,
                                    timeout=180), node.output()[-3000:]
        assert replay.wait(timeout=30) == 0
    finally:
        collector.close()
        rc = node.stop(sig)
    assert rc == (-signal.SIGKILL if sig == signal.SIGKILL else 0), node.output()[-2000:]
    counts = {}
    for topic, *_ in iter_raw(recording):
        counts[topic] = counts.get(topic, 0) + 1
    # Every stow scored before the signal was flushed with its prediction and score.
    assert counts.get('/forest/foresight') == EVENTS, counts
    assert counts.get('/forest/score') == EVENTS, counts
    assert counts.get('/stow/context') == EVENTS, counts
    assert (recording / 'metadata.yaml').exists() == (sig != signal.SIGKILL)
