# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""fallback: auto over real DDS: a bag replayed through foresight_node switches each mode to
copy-paste + gravity once its self-score measures FOREST worse, flags those results, keeps
scoring FOREST, and a PredictStow call follows the switch there and back."""

import os
import signal

import numpy as np
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from forest_model.bag import iter_events
from forest_model.launch import NodeProcess, local_ros_env
from forest_model.online.engine import ForesightEngine, StowQuery
from forest_model.types import StowMode
from forest_ros import convert

from .collector import Collector
from .stows import predict_request, start_foresight

EVENTS, MIN_COUNT, WINDOW = 12, 3, 4
FLAG = {StowMode.DIRECT_INSERT: 'FOREST measured worse on direct inserts',
        StowMode.SWEEP_INSERT: 'FOREST measured worse on sweep inserts'}


def test_fallback_switches_per_mode_and_back(ros_context, world_checkpoint, sample_test_bag,
                                             tmp_path):
    events = [e for _, e in zip(range(EVENTS), iter_events(sample_test_bag))]
    by_mode = {}
    for mode in StowMode:
        by_mode[mode] = [e for e in events if e.intent.mode == mode]
        assert len(by_mode[mode]) > MIN_COUNT, 'the replayed stows need both modes'
    collector = Collector(ros_context)
    # FOREST must beat CP+G by a whole N-IoU: measured worse in every mode once MIN_COUNT
    # stows of it are scored.
    foresight = start_foresight(tmp_path, world_checkpoint, fallback='auto',
                                fallback_window=WINDOW, fallback_min_count=MIN_COUNT,
                                fallback_confidence=0.9, fallback_margin=1.0,
                                status_period_s=0.2)
    replay = None
    try:
        assert foresight.wait_for_log('ready', timeout=60), foresight.output()
        assert collector.wait_for_publishers(('forest/foresight', 'forest/score'), timeout=30)
        env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'l')
        replay = NodeProcess('bag_replay', {'bag': str(sample_test_bag), 'rate': 8.0,
                                            'max_events': EVENTS},
                             env=env, log_path=tmp_path / 'replay.log')
        m = collector.messages

        def states():
            return tuple(collector.status_value(f'{mode.name.lower()}_state')
                         for mode in StowMode)

        done = collector.spin_until(lambda: len(m['forest/score']) >= EVENTS and
                                    states() == ('fallback', 'fallback'), timeout=40)
        assert done, (len(m['forest/score']), states(), foresight.output()[-3000:])
        assert replay.wait(timeout=10) == 0, replay.output()
        # Two statuses more: the node published them after the last score was counted.
        seen = len(m['/diagnostics'])
        assert collector.spin_until(lambda: len(m['/diagnostics']) >= seen + 2, timeout=10)
        assert collector.status_value('fallback') == 'auto'
        diagnostics = {key: collector.status_value(key) for key in (
            'direct_insert_window_count', 'sweep_insert_window_count',
            'direct_insert_difference_upper_bound', 'sweep_insert_mean_n_iou',
            'sweep_insert_mean_baseline_n_iou')}

        # PredictStow follows the states: both candidates flagged, then a margin of -1 (FOREST
        # is never worse by it) switches both modes back at once.
        client = collector.predict_client()
        params = AsyncParameterClient(collector.node, 'foresight_node')
        assert params.wait_for_services(timeout_sec=20)

        intents = [by_mode[mode][0].intent for mode in StowMode]

        def call(stow_id):
            answer = collector.call(client, predict_request(events[0], stow_id, intents))
            assert answer.success, answer.message
            return answer.results

        on_fallback = call('predict-on-fallback')
        future = params.set_parameters([Parameter('fallback_margin', value=-1.0)])
        assert collector.spin_until(future.done, timeout=20)
        assert all(r.successful for r in future.result().results), future.result()
        back = call('predict-after-switch-back')
        assert collector.spin_until(lambda: states() == ('forest', 'forest'), timeout=10)
    finally:
        if replay is not None:
            replay.stop()
        foresight_rc = foresight.stop(signal.SIGINT)
        collector.close()
    assert foresight_rc == 0, foresight.output()[-3000:]

    # Every stow is scored, with FOREST's own prediction (not the CP+G answer it published).
    results = {r.stow_id: r for r in m['forest/foresight']}
    scores = {s.stow_id: s for s in m['forest/score']}
    assert set(results) == set(scores) == {e.stow_id for e in events}
    # The node's own order (one publisher per topic, reliable: received as published). On a
    # loaded machine a stow's parts can complete after a later stow's, so it need not be the
    # bag's order, and the fallback state is decided in the node's.
    published = {r.stow_id: i for i, r in enumerate(m['forest/foresight'])}
    scored = {s.stow_id: i for i, s in enumerate(m['forest/score'])}
    engine = ForesightEngine.load(world_checkpoint)
    flagged_scores = []
    for mode in StowMode:
        stows = sorted(by_mode[mode], key=lambda e: published[e.stow_id])
        flagged = [FLAG[mode] in results[e.stow_id].model for e in stows]
        # Never before MIN_COUNT scored stows of this mode; from then on (margin 1) always.
        why = (mode.name, flagged,
               [(r.stow_id, r.model, r.message) for r in m['forest/foresight']],
               [s.stow_id for s in m['forest/score']], foresight.output()[-4000:])
        assert not any(flagged[:MIN_COUNT]), why
        first = flagged.index(True)
        assert all(flagged[first:]), why
        for e in stows[first:]:
            r = results[e.stow_id]
            assert r.success and r.model.startswith('copy-paste+gravity (fallback: ')
            assert r.message.startswith('answered from copy-paste+gravity, not ')
            assert 'with 90% confidence' in r.message and (r.steps, r.confidence) == (0, 0.0)
            query = StowQuery(stow_id=e.stow_id, pre_rgb=e.pre_rgb, pre_labels=e.pre_labels,
                              induct_rgb=e.induct_rgb, props=e.props,
                              bin_width_m=e.bin_width_m, bin_height_m=e.bin_height_m)
            expected = engine.predict_baseline(query, [e.intent])[0].label_image
            assert np.array_equal(convert.image_to_array(r.label_image, field='label_image',
                                                         encodings=('mono16',)), expected)
            flagged_scores.append(scores[e.stow_id])
        for e in stows[:first]:
            assert results[e.stow_id].model == engine.name and not results[e.stow_id].message
        # The diagnostics' window holds this mode's last WINDOW scores.
        assert diagnostics[f'{mode.name.lower()}_window_count'] == str(min(WINDOW, len(stows)))
        last = [scores[e.stow_id]
                for e in sorted(stows, key=lambda e: scored[e.stow_id])[-WINDOW:]]
        if mode == StowMode.SWEEP_INSERT:
            assert float(diagnostics['sweep_insert_mean_n_iou']) == \
                round(sum(s.n_iou for s in last) / len(last), 4)
            assert float(diagnostics['sweep_insert_mean_baseline_n_iou']) == \
                round(sum(s.baseline_n_iou for s in last) / len(last), 4)
    assert float(diagnostics['direct_insert_difference_upper_bound']) < 1.0
    assert any(s.n_iou != s.baseline_n_iou for s in flagged_scores)   # FOREST was scored

    assert [FLAG[StowMode(r.intent.mode)] in r.model for r in on_fallback] == [True, True]
    assert [r.model for r in back] == [engine.name] * 2 and back[0].steps == 1
