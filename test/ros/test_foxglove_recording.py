# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""config/foxglove_layout.json shows what foresight_node records: every topic it names is in
a real recording, every plotted field is in that topic's messages and has a number to plot."""

import math
import signal

from foxglove_layout import image_topics, load, message_paths, scripts, source_topics

from forest_model.bag import bag_info, forest_typestore, iter_raw

from .collector import record_scored_stows

STOWS = 2


def test_layout_topics_and_fields_are_recorded(ros_context, world_checkpoint, sample_test_bag,
                                               tmp_path):
    rc, output = record_scored_stows(ros_context, world_checkpoint, sample_test_bag, tmp_path,
                                     STOWS, signal.SIGTERM)
    recording = tmp_path / 'recording'
    assert rc == 0 and (recording / 'metadata.yaml').exists(), output[-2000:]  # closed cleanly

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
