# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""config/foxglove_layout.json is a whole Foxglove layout (no ROS here; test/ros/
test_foxglove_recording.py checks its topics and fields against a real recording)."""

from foxglove_layout import (
    image_topics,
    load,
    message_paths,
    panel_ids,
    scripts,
    source_topics,
)

from forest_model.bag.schema import TOPICS

PANEL_TYPES = {'Image', 'Plot', 'RawMessages'}


def test_every_panel_in_the_layout_has_its_config():
    layout = load()
    assert {'configById', 'globalVariables', 'userNodes', 'layout'} <= set(layout)
    ids = panel_ids(layout['layout'])
    assert len(ids) == len(set(ids)), ids
    assert set(ids) == set(layout['configById']), 'a panel without config or a config unused'
    assert {pid.split('!')[0] for pid in ids} <= PANEL_TYPES, ids


def test_user_scripts_feed_image_panels_from_recorded_topics():
    layout = load()
    by_output = scripts(layout)
    assert len(by_output) == len(layout['userNodes'])
    shown = set(image_topics(layout).values())
    for output, script in by_output.items():
        # Foxglove publishes a user script's output under /studio_script/
        assert output.startswith('/studio_script/'), output
        assert output in shown, f'{script.name}: nothing shows {output}'
        assert f'Input<"{script.inputs[0]}">' in script.source, script.name


def test_named_topics_are_the_nodes_topics():
    layout = load()
    recorded_inputs = {t.name for t in TOPICS.values()}
    outputs = {'/forest/foresight', '/forest/score', '/forest/dlo', '/forest/overlay'}
    assert source_topics(layout) <= recorded_inputs | outputs
    assert {'/stow/pre/image', '/stow/post/masks', '/forest/foresight', '/forest/score',
            '/forest/overlay'} <= source_topics(layout)
    plotted = {p.text for paths in message_paths(layout).values() for p in paths}
    assert {'/forest/score{success==true}.n_iou',
            '/forest/foresight{success==true}.latency_ms'} <= plotted
