# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""bag_replay waits for subscribers only where a node reads the topic."""

from forest_model.bag.schema import TOPICS
from forest_ros.bag_replay import wanted_subscribers


def test_measurement_topics_wait_for_nobody():
    names = [t.name for t in TOPICS.values()]
    got = wanted_subscribers(names, 2)
    assert got[TOPICS['context'].name] == got[TOPICS['pre_image'].name] == 2
    assert got[TOPICS['post_image'].name] == got[TOPICS['outcome'].name] == 1
    # no node subscribes to the true identities or to a branched stow's place in its group:
    # a branched simulator bag must not keep the replay waiting out its timeout
    assert TOPICS['ground_truth'].name not in got and TOPICS['branch'].name not in got
    assert wanted_subscribers(names, 0)[TOPICS['context'].name] == 0


def test_the_induct_stations_optional_topics_are_waited_for_as_pre_stow_topics():
    # both nodes subscribe to them whether or not the cell has them (induct_side_camera,
    # item_dimensions), so a replay of a bag that holds them waits for their subscribers too
    optional = [TOPICS['induct_side_image'].name, TOPICS['dimensions'].name]
    got = wanted_subscribers([TOPICS['context'].name, *optional], 2)
    assert got == {TOPICS['context'].name: 2, optional[0]: 2, optional[1]: 2}
