# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""bag_replay -> foresight_node -> planner_node as separate processes over real DDS."""

import os
import signal

import numpy as np

from forest_model.bag import iter_events, iter_raw
from forest_model.demo import summarize
from forest_model.launch import NodeProcess, local_ros_env

from .collector import Collector

EVENTS = 6


def test_replay_predict_score_plan_record(ros_context, world_checkpoint, sample_test_bag,
                                          tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    expected = []
    for event in iter_events(sample_test_bag):
        expected.append(event)
        if len(expected) == EVENTS:
            break
    recording, choices = tmp_path / 'recording', tmp_path / 'choices.jsonl'
    collector = Collector(ros_context)
    foresight = NodeProcess('foresight_node', {
        'model_path': str(world_checkpoint), 'steps': 5, 'record_path': str(recording),
        'overlay_dir': str(tmp_path / 'overlays'), 'status_period_s': 0.5},
        env=env, log_path=tmp_path / 'foresight.log')
    planner = NodeProcess('planner_node', {'steps': 3, 'samples': 4, 'choices_path': str(choices)},
                          env=env, log_path=tmp_path / 'planner.log')
    replay = None
    try:
        assert foresight.wait_for_log('ready', timeout=120), foresight.output()
        assert collector.wait_for_publishers(
            ('forest/foresight', 'forest/score', 'forest/dlo', 'forest/overlay',
             'planner/choice'), timeout=60), planner.output()
        replay = NodeProcess('bag_replay', {
            'bag': str(sample_test_bag), 'rate': 1.0, 'max_events': EVENTS,
            'wait_for_subscribers': 2}, env=env, log_path=tmp_path / 'replay.log')
        m = collector.messages
        done = collector.spin_until(
            lambda: len(m['forest/score']) >= EVENTS and len(m['planner/choice']) >= EVENTS,
            timeout=240)
        assert done, (f"scores {len(m['forest/score'])}, choices {len(m['planner/choice'])}\n"
                      + foresight.output()[-3000:] + planner.output()[-2000:])
        assert replay.wait(timeout=30) == 0, replay.output()
    finally:
        if replay is not None:
            replay.stop()
        planner_rc = planner.stop()
        foresight_rc = foresight.stop(signal.SIGINT)
        collector.close()
    assert foresight_rc == 0 and planner_rc == 0, foresight.output()[-3000:]

    ids = [e.stow_id for e in expected]
    predictions = {r.stow_id: r for r in m['forest/foresight']}
    scores = {s.stow_id: s for s in m['forest/score']}
    choices_by_id = {c.stow_id: c for c in m['planner/choice']}
    assert set(predictions) == set(scores) == set(choices_by_id) == set(ids)
    for event in expected:
        result = predictions[event.stow_id]
        n_pre = len(np.setdiff1d(np.unique(event.pre_labels), [0]))
        assert result.success and len(result.slot_masks) == n_pre + 1
        h, w = event.pre_rgb.shape[:2]
        assert (result.label_image.height, result.label_image.width) == (h, w)
        assert result.label_image.encoding == 'mono16' and result.steps == 5
        assert 0.0 <= result.confidence <= 1.0 and np.isfinite(result.dlo_m)
        choice = choices_by_id[event.stow_id]
        assert choice.success, choice.message
        assert len(choice.candidates) >= 2 and choice.chosen_index < len(choice.candidates)
        assert choice.reason.startswith(f'candidate {choice.chosen_index}')
    scored = [s for s in scores.values() if s.success]
    assert len(scored) >= EVENTS - 1, [s.message for s in scores.values()]
    for s in scored:
        assert 0.0 <= s.n_iou <= 1.0 and 0.0 <= s.baseline_n_iou <= 1.0
        assert np.isfinite(s.dlo_error_m)
    assert len(m['forest/dlo']) == EVENTS and len(m['forest/overlay']) == EVENTS
    assert len(list((tmp_path / 'overlays').glob('*.png'))) == EVENTS
    assert collector.status_value('predictions') is not None

    # The recording, closed cleanly on SIGINT, holds every input and output.
    topics = {}
    for topic, *_ in iter_raw(recording):
        topics[topic] = topics.get(topic, 0) + 1
    for topic in ('/stow/context', '/stow/pre/image', '/stow/pre/masks', '/stow/induct/image',
                  '/stow/post/image', '/stow/post/masks', '/forest/foresight', '/forest/score'):
        assert topics.get(topic) == EVENTS, topics
    assert (recording / 'metadata.yaml').exists()
    summary = summarize(recording, choices)
    assert summary['events'] == EVENTS and summary['predictions'] == EVENTS
    assert summary['planner']['choices'] == EVENTS
    recorded = list(iter_events(recording))
    assert [e.stow_id for e in recorded] == ids
    assert np.array_equal(recorded[0].pre_labels, expected[0].pre_labels)
