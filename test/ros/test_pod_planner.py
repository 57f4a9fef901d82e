# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Pod decisions over real DDS: bag_replay publishes the pod sample bag on pod/stow,
planner_node asks foresight_node (PredictPod) and answers every pod stow with exactly one
planner/choice naming a bin and an intent; hostile pod stows get success=false with the
reason, or a warning for bytes that do not decode, and the planner keeps serving."""

import json
import math
import os
from pathlib import Path
import time

from forest_interfaces.msg import BinState, PodStow
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy

from forest_model.bag import bag_info, iter_pod_stows
from forest_model.launch import NodeProcess, local_ros_env
from forest_ros import convert

from .collector import Collector
from .stows import header, start_foresight, warnings

POD_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'sample_pod'
DEADLINE_S = 20.0
BASE = 1_970_000_000_000_000_000   # stamps of this file's own pod stows


def pod_message(record, stow_id: str, stamp_ns: int) -> PodStow:
    """A PodStow of a bag's PodStowRecord, under another stow_id and stamp."""
    hdr = header(stamp_ns)
    msg = PodStow(header=hdr, stow_id=stow_id, pod_id=record.pod_id,
                  induct_image=convert.array_to_image(record.induct_rgb, 'rgb8', hdr),
                  item=convert.props_to_msg(record.props))
    msg.bins = [BinState(bin_id=b.bin_id, pre_image=convert.array_to_image(b.pre_rgb, 'rgb8'),
                         pre_masks=convert.array_to_image(b.pre_labels, 'mono16'),
                         bin_width_m=b.bin_width_m, bin_height_m=b.bin_height_m)
                for b in record.bins]
    return msg


def _check_choice(choice, record, round_trip_limit_ms: float) -> None:
    assert choice.success, choice.message
    n = len(choice.candidates)
    assert n >= 2 and choice.chosen_index < n
    assert len(choice.candidate_bin) == n == len(choice.candidate_dlo_m) == len(
        choice.candidate_confidence)
    assert 0 <= choice.chosen_bin < len(record.bins)
    assert choice.bin_id == record.bins[choice.chosen_bin].bin_id
    assert choice.candidate_bin[choice.chosen_index] == choice.chosen_bin
    assert all(0 <= b < len(record.bins) for b in choice.candidate_bin)
    assert list(choice.candidate_bin) == sorted(choice.candidate_bin)   # bin by bin
    assert list(choice.chosen.placement_box) == list(
        choice.candidates[choice.chosen_index].placement_box)
    assert choice.reason.startswith(f'bin {choice.bin_id}, candidate ')
    assert all(np.isfinite(choice.candidate_dlo_m))
    assert all(0.0 <= c <= 1.0 for c in choice.candidate_confidence)
    round_trip = float(choice.message.split('round trip ')[1].split(' ms')[0])
    assert round_trip < round_trip_limit_ms, choice.message


def test_pod_stows_get_one_choice_each_and_hostile_ones_a_reason(ros_context, world_checkpoint,
                                                                 tmp_path):
    records = list(iter_pod_stows(POD_BAG))
    assert len(records) == bag_info(POD_BAG).pod_stows == 6
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    collector = Collector(ros_context, 'pod_planner_test')
    pub = collector.node.create_publisher(
        PodStow, 'pod/stow', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    foresight = start_foresight(tmp_path, world_checkpoint)
    # the pod objective 'value': the shipped value head ranks (its features read the
    # capacity DLO the default objective ranks by)
    planner = NodeProcess('planner_node', {'steps': 1, 'samples': 1, 'deadline_s': DEADLINE_S,
                                           'pod_objective': 'value',
                                           'choices_path': str(tmp_path / 'choices.jsonl')},
                          env=env, log_path=tmp_path / 'planner.log')
    replay = None
    try:
        assert foresight.wait_for_log('ready', timeout=120), foresight.output()
        assert collector.wait_for_publishers(('planner/choice',), timeout=60), planner.output()
        assert collector.spin_until(lambda: pub.get_subscription_count() >= 1, 60)
        m = collector.messages['planner/choice']
        replay = NodeProcess('bag_replay', {'bag': str(POD_BAG), 'rate': 1.0,
                                            'wait_for_subscribers': 1},
                             env=env, log_path=tmp_path / 'replay.log')
        done = collector.spin_until(lambda: len(m) >= len(records), timeout=240)
        assert done, (f'{len(m)} choices\n' + planner.output()[-3000:]
                      + foresight.output()[-2000:])
        assert replay.wait(timeout=30) == 0, replay.output()
        by_id = {}
        for choice in m:
            assert choice.stow_id not in by_id, f'two choices for {choice.stow_id}'
            by_id[choice.stow_id] = choice
        assert set(by_id) == {r.stow_id for r in records}
        for record in records:
            _check_choice(by_id[record.stow_id], record, DEADLINE_S * 1e3)
        assert len({c.chosen_bin for c in by_id.values()}) >= 1

        # hostile: bytes that are no PodStow (a warning, no choice), then a pod stow whose
        # every bin is unusable (NaN width; label image of another size), then a good one
        before = len(m)
        pub.publish(b'\x00\x01\x00\x00garbage')
        bad = pod_message(records[0], 'pod-hostile', BASE)
        bad.bins = bad.bins[:2]
        bad.bins[0].bin_width_m = math.nan
        bad.bins[1].pre_masks = convert.array_to_image(np.zeros((5, 7), np.uint16), 'mono16')
        sent = time.monotonic()
        pub.publish(bad)
        good = pod_message(records[1], 'pod-after', BASE + 1)
        pub.publish(good)
        assert collector.spin_until(lambda: {'pod-hostile', 'pod-after'} <= {
            c.stow_id for c in m[before:]}, 120), planner.output()[-3000:]
        new = {c.stow_id: c for c in m[before:]}
        assert len(m) - before == 2, [c.stow_id for c in m[before:]]
        hostile = new['pod-hostile']
        assert not hostile.success and 'cannot plan' in hostile.message, hostile.message
        assert 'bin_width_m' in hostile.message and 'pre_masks' in hostile.message, \
            hostile.message
        assert time.monotonic() - sent < DEADLINE_S
        _check_choice(new['pod-after'], records[1], DEADLINE_S * 1e3)
        assert collector.spin_until(lambda: warnings(planner, 'cannot decode'), 10), \
            planner.output()[-2000:]
        assert planner.running() and foresight.running()
    finally:
        if replay is not None:
            replay.stop()
        collector.close()
        planner_rc = planner.stop()
        foresight.stop()
    assert planner_rc == 0, planner.output()[-2000:]
    log = (tmp_path / 'choices.jsonl').read_text().splitlines()
    assert len(log) == len(records) + 2
    ranked = [json.loads(line) for line in log if json.loads(line)['success']]
    assert ranked and all(r['objective']['dlo'] == 'value' for r in ranked)
    assert all(len(r['dlo_value_m']) == r['candidates'] for r in ranked)
