# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""config/foxglove_layout.json shows what foresight_node records: every topic it names is in
a real recording, every plotted field is in that topic's messages and has a number to plot."""

import math
import os
import signal

from foxglove_layout import image_topics, load, message_paths, scripts, source_topics

from forest_model.bag import bag_info, forest_typestore, iter_raw
from forest_model.launch import NodeProcess, local_ros_env

from .collector import Collector

STOWS = 2


def test_layout_topics_and_fields_are_recorded(ros_context, world_checkpoint, sample_test_bag,
                                               tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    recording = tmp_path / 'recording'
    collector = Collector(ros_context, 'foxglove_layout_test')
    node = NodeProcess('foresight_node', {'model_path': str(world_checkpoint), 'steps': 2,
                                          'record_path': str(recording)},
                       env=env, log_path=tmp_path / 'foresight.log')
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        # forest/score is volatile: wait for its publisher before the stows arrive
        assert collector.wait_for_publishers(('forest/score',), timeout=60), node.output()
        replay = NodeProcess('bag_replay', {'bag': str(sample_test_bag), 'rate': 2.0,
                                            'max_events': STOWS}, env=env,
                             log_path=tmp_path / 'replay.log')
        # each score is recorded as it is published; SIGTERM then closes the recording
        assert collector.spin_until(lambda: len(collector.messages['forest/score']) >= STOWS,
                                    timeout=180), node.output()[-3000:]
        assert replay.wait(timeout=30) == 0
    finally:
        collector.close()
        assert node.stop(signal.SIGTERM) == 0, node.output()[-2000:]
    assert (recording / 'metadata.yaml').exists(), node.output()[-2000:]   # closed cleanly

    layout = load()
    recorded = bag_info(recording).topics
    named = source_topics(layout)
    assert named <= set(recorded), (named, recorded)
    for topic in image_topics(layout).values():
        if topic not in scripts(layout):
            assert recorded[topic][0] == 'sensor_msgs/msg/Image', topic

    store = forest_typestore()
    messages: dict[str, list] = {}
    for topic, msgtype, data, _ in iter_raw(recording):
        messages.setdefault(topic, []).append(store.deserialize_cdr(data, msgtype))
    for script in scripts(layout).values():
        for topic in script.inputs:
            for field in script.message_fields():
                assert hasattr(messages[topic][0], field), (script.name, topic, field)
    for paths in message_paths(layout).values():
        for path in paths:
            if not path.fields:   # a raw-message panel shows the whole message
                continue
            values = [v for msg in messages[path.topic] for v in path.values(msg)]
            assert values, f'{path.text}: no message passes its filter'
            assert all(isinstance(v, int | float) and math.isfinite(v) for v in values), \
                (path.text, values)
