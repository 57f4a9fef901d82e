# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The induct station's optional inputs at the nodes' ROS surface: the side image and the
catalogue dimensions in PredictStow requests and on the /stow topics, where the cell has them
(induct_side_camera, item_dimensions). A bad one costs only itself; bullet stows (induct
camera at 300 px/m), real nodes over real DDS."""

import math
import os
import threading

from forest_interfaces.msg import ItemDimensions
from forest_interfaces.srv import PredictStow
import numpy as np
import pytest
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from forest_model.bag import iter_events
from forest_model.launch import NodeProcess, local_ros_env
from forest_model.online.engine import StowQuery
from forest_model.sim import SimConfig, generate_events
from forest_model.sim.bullet.cell import INDUCT_PX_PER_M
from forest_ros import convert
from forest_ros.foresight_node import ForesightNode
from forest_ros.params import node_sampling
from forest_ros.planner_node import PlannerNode

from .collector import Collector
from .stows import (
    PRE,
    STATION,
    StowSender,
    serialized,
    start_foresight,
    stow_messages,
    warnings,
)

BASE = 1_970_000_000_000_000_000   # stamps of this file's stows: far from the sample bags'
PX = float(INDUCT_PX_PER_M)


@pytest.fixture(scope='module')
def events():
    """Bullet stows: each has a side image; the first has catalogue edges, the second none."""
    got = list(generate_events(4, 7, config=SimConfig(height_px=64, engine='bullet',
                                                      family='randomized'), progress=False))
    assert all(e.induct_side_rgb is not None for e in got)
    assert got[0].dimensions is not None and got[0].dimensions.has_edges
    got[1].dimensions = None   # a stow the catalogue has no record of
    return got


def _blank(image: np.ndarray) -> np.ndarray:
    """The image's tray colour everywhere: a side camera that saw no item."""
    return np.broadcast_to(image[0, 0], image.shape).copy()


def _request(event, stow_id: str) -> PredictStow.Request:
    """A request for the stow with its side image and dimensions (where it has them)."""
    request = convert.predict_request(event, [event.intent], steps=1, samples=1, seed=0)
    request.stow_id = stow_id
    return request


def test_predict_stow_refuses_implausible_dimensions_and_reads_past_a_blank_side_image(
        ros_context, world_checkpoint, events, tmp_path):
    node = start_foresight(tmp_path, world_checkpoint, induct_px_per_m=PX)
    collector = Collector(ros_context, 'station_requests')
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        client = collector.predict_client()
        e = events[0]
        for field, value, expect in (
                ('length_m', math.nan, 'dimensions.length_m: expected a size >= 0'),
                ('width_m', -0.05, 'dimensions.width_m: expected a size >= 0'),
                ('height_m', 10.0, 'dimensions.height_m: 10 is not a plausible item size')):
            request = _request(e, f'bad-{field}')
            setattr(request.dimensions, field, value)
            answer = collector.call(client, request)
            assert not answer.success and expect in answer.message, (field, answer.message)
        # still serving: the stow with its side image and dimensions
        answer = collector.call(client, _request(e, 'good'))
        assert answer.success and answer.message == '1 predictions', answer.message
        assert answer.results[0].message == ''
        # a side camera that saw no item: the top view (with the catalogue's edges), and the
        # caller is told
        blank = _request(e, 'blank')
        blank.induct_side_image = convert.array_to_image(_blank(e.induct_side_rgb), 'rgb8')
        answer = collector.call(client, blank)
        assert answer.success, answer.message
        assert '; item read from the top view and the catalogue edges: ' in answer.message
        assert 'the top view is used' in answer.message, answer.message
        assert 'item read from the top view' in answer.results[0].message
        # a side image that is no colour image is the caller's error, named
        wrong = _request(e, 'wrong')
        wrong.induct_side_image.encoding = 'mono8'
        answer = collector.call(client, wrong)
        assert not answer.success and 'induct_side_image' in answer.message, answer.message
        # a stow without catalogue edges, from its side image
        answer = collector.call(client, _request(events[1], 'no-dims'))
        assert answer.success and answer.message == '1 predictions', answer.message
        assert node.running()
    finally:
        collector.close()
        rc = node.stop()
    assert rc == 0, node.output()[-2000:]


def test_an_old_style_request_is_answered_as_before(ros_context, world_checkpoint, events):
    """A request that leaves induct_side_image empty and dimensions at zero (one built before
    they existed) is the query of its other fields: the same masks, seed for seed."""
    node = ForesightNode(context=ros_context, parameter_overrides=[
        Parameter('model_path', value=str(world_checkpoint)),
        Parameter('induct_px_per_m', value=PX)])
    executor = MultiThreadedExecutor(num_threads=2, context=ros_context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    collector = Collector(ros_context, 'station_old_style')
    try:
        client = collector.predict_client()
        e = events[0]
        intent = convert.intent_from_msg(convert.intent_to_msg(e.intent))
        old = PredictStow.Request(stow_id='old', steps=2, samples=2, seed=3)
        old.pre_image = convert.array_to_image(e.pre_rgb, 'rgb8')
        old.pre_masks = convert.array_to_image(e.pre_labels, 'mono16')
        old.induct_image = convert.array_to_image(e.induct_rgb, 'rgb8')
        old.item = convert.props_to_msg(e.props)
        old.bin_width_m, old.bin_height_m = e.bin_width_m, e.bin_height_m
        old.candidates = [convert.intent_to_msg(intent)]
        answer = collector.call(client, old)
        assert answer.success and answer.message == '1 predictions', answer.message
        # what the node computed for it before: the query of the old fields (the bin size as
        # the request's float32 carries it), at the request's sampling
        query = StowQuery(stow_id='old', pre_rgb=e.pre_rgb, pre_labels=e.pre_labels,
                          induct_rgb=e.induct_rgb, props=e.props,
                          bin_width_m=float(np.float32(e.bin_width_m)),
                          bin_height_m=float(np.float32(e.bin_height_m)))
        sampling = node.policy.request(1, steps=2, samples=2, seed=3, defaults=node_sampling(
            lambda n: node.get_parameter(n).value, node.engine.model.sampling))
        expected = node.engine.predict(query, [intent], sampling=sampling)[0]
        assert expected.item_source == 'top' and not expected.item_warnings
        got = answer.results[0]
        labels = convert.image_to_array(got.label_image, field='label_image',
                                        encodings=('mono16',))
        # one computation (the same engine object, inputs, seed and threads in this process);
        # the request's new fields must not change it
        assert np.array_equal(labels, expected.label_image)  # exact: one computation
        masks = [convert.image_to_array(m, field='slot', encodings=('mono8',)) > 0
                 for m in got.slot_masks]
        assert len(masks) == len(expected.slot_masks)
        assert all(np.array_equal(a, b)  # exact: one computation
                   for a, b in zip(masks, expected.slot_masks))
    finally:
        collector.close()
        executor.shutdown()
        spinner.join(timeout=30)
        node.close()
        node.destroy_node()


def test_topic_stows_wait_for_the_station_and_survive_its_bad_parts(
        ros_context, world_checkpoint, events, tmp_path):
    recording = tmp_path / 'recording'
    node = start_foresight(tmp_path, world_checkpoint, induct_px_per_m=PX,
                           induct_side_camera=True, item_dimensions=True, sync_timeout_s=3.0,
                           record_path=str(recording))
    collector = Collector(ros_context, 'station_topics')
    sender = StowSender(collector)
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        assert sender.wait_matched(parts=PRE + STATION), node.output()
        assert collector.wait_for_publishers(('forest/foresight', '/diagnostics'), timeout=60)
        stamps = {name: BASE + i for i, name in enumerate(
            ('stray', 'good', 'garbage', 'blank', 'no-side', 'after'))}
        # a side image whose stamp matches no stow
        stray = stow_messages(events[2], stamps['stray'], 'stray')
        sender.publish('induct_side_image', stray['induct_side_image'])
        sender.send(events[0], stamps['good'], 'good', parts=PRE + STATION)
        # a side image cut short (its stamp still readable) and NaN dimensions
        bad = stow_messages(events[0], stamps['garbage'], 'garbage')
        side = serialized(bad['induct_side_image'])
        bad['dimensions'].length_m = math.nan
        for part in PRE + ('dimensions',):
            sender.publish(part, bad[part])
        sender.publish('induct_side_image', side[:len(side) // 2])
        sender.publish('induct_side_image', b'\x07 no stamp here')   # nothing to file it under
        blank = stow_messages(events[1], stamps['blank'], 'blank')
        blank['induct_side_image'] = convert.array_to_image(
            _blank(events[1].induct_side_rgb), 'rgb8', blank['induct_side_image'].header)
        for part in PRE + STATION:
            sender.publish(part, blank[part])
        sender.send(events[3], stamps['no-side'], 'no-side', parts=PRE + ('dimensions',))
        sender.send(events[2], stamps['after'], 'after', parts=PRE + STATION)

        def results():
            return {r.stow_id: r for r in collector.messages['forest/foresight']}
        assert collector.spin_until(lambda: {'good', 'garbage', 'blank', 'after'} <= set(
            results()), 120), node.output()[-3000:]
        got = results()
        assert all(got[s].success for s in ('good', 'garbage', 'blank', 'after')), \
            {s: r.message for s, r in got.items()}
        assert got['good'].message == '' and got['garbage'].message == ''
        assert got['blank'].message.startswith('item read from the top view: ')
        assert warnings(node, rf"/stow/induct/side_image: cannot decode .*stamp "
                              rf"{stamps['garbage']} .*filed as absent")
        assert warnings(node, rf"/stow/induct/dimensions: dimensions.length_m: .*stamp "
                              rf"{stamps['garbage']} .*filed as absent")
        assert warnings(node, rf"stamp {stamps['blank']} \(stow 'blank'\): item read from the "
                              'top view')
        # the stray side image and the stow without one are dropped at the timeout, alone
        for what in ('stray', 'no-side'):
            assert collector.spin_until(lambda what=what: warnings(
                node, f'dropped incomplete stow.*at stamp {stamps[what]}.*missing'), 30), \
                node.output()[-3000:]
        assert warnings(node, rf"stamp {stamps['no-side']}.*missing \['induct_side_image'\]")
        assert 'no-side' not in results() and 'stray' not in results()

        def counted(key, least):
            return int(collector.status_value(key) or 0) >= least
        assert collector.spin_until(lambda: counted('unusable_parts', 2) and counted(
            'item_fallbacks', 1) and counted('dropped', 2) and counted('decode_errors', 2), 30), \
            [(k, collector.status_value(k)) for k in ('unusable_parts', 'item_fallbacks',
                                                      'dropped', 'decode_errors')]
        assert int(collector.status_value('ignored')) == 0
        assert node.running()
    finally:
        collector.close()
        rc = node.stop()
    assert rc == 0, node.output()[-2000:]
    # the recording holds what the node read: a part filed as absent is not in it
    recorded = {e.stow_id: e for e in iter_events(recording)}
    assert set(recorded) == {'good', 'garbage', 'blank', 'after'}
    assert np.array_equal(recorded['good'].induct_side_rgb, events[0].induct_side_rgb)
    assert recorded['good'].dimensions.edges_m == pytest.approx(events[0].dimensions.edges_m)
    assert recorded['garbage'].induct_side_rgb is None
    assert recorded['garbage'].dimensions is None
    assert np.array_equal(recorded['blank'].induct_side_rgb, _blank(events[1].induct_side_rgb))
    assert not any(e.extras.get('dropped') for e in recorded.values())


def test_the_planner_forwards_the_station_and_files_its_bad_parts_as_absent(
        ros_context, world_checkpoint, events, tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    # the server takes images of 20000 pixels at most: a larger side image forwarded by the
    # planner is refused by name, which shows that it was forwarded
    foresight = start_foresight(tmp_path, world_checkpoint, induct_px_per_m=PX,
                                induct_side_camera=True, max_image_pixels=20000)
    planner = NodeProcess('planner_node', {'steps': 1, 'samples': 1, 'deadline_s': 60.0,
                                           'induct_px_per_m': PX, 'induct_side_camera': True},
                          env=env, log_path=tmp_path / 'planner.log')
    collector = Collector(ros_context, 'station_planner')
    sender = StowSender(collector)
    parts = PRE + ('induct_side_image',)
    try:
        assert foresight.wait_for_log('ready', timeout=120), foresight.output()
        assert sender.wait_matched(subscribers=2, timeout=60, parts=parts), planner.output()
        assert collector.wait_for_publishers(('planner/choice',), timeout=60)
        sender.send(events[0], BASE + 100, 'plan-good', parts=parts)
        bad = stow_messages(events[1], BASE + 101, 'plan-garbage')
        for part in PRE:
            sender.publish(part, bad[part])
        side = serialized(bad['induct_side_image'])
        sender.publish('induct_side_image', side[:len(side) // 2])
        big = stow_messages(events[2], BASE + 102, 'plan-big')
        big['induct_side_image'] = convert.array_to_image(
            np.full((200, 200, 3), 90, np.uint8), 'rgb8', big['induct_side_image'].header)
        for part in parts:
            sender.publish(part, big[part])

        def choices():
            return {c.stow_id: c for c in collector.messages['planner/choice']}
        assert collector.spin_until(lambda: {'plan-good', 'plan-garbage', 'plan-big'} <= set(
            choices()), 120), planner.output()[-3000:] + foresight.output()[-2000:]
        got = choices()
        assert got['plan-good'].success, got['plan-good'].message
        assert got['plan-garbage'].success, got['plan-garbage'].message
        assert warnings(planner, rf'side_image: cannot decode.*stamp {BASE + 101}.*absent'), \
            planner.output()[-2000:]
        assert not got['plan-big'].success
        assert 'induct_side_image' in got['plan-big'].message, got['plan-big'].message
        assert 'max_image_pixels = 20000' in got['plan-big'].message
        assert planner.running() and foresight.running()
    finally:
        collector.close()
        planner_rc = planner.stop()
        foresight_rc = foresight.stop()
    assert planner_rc == 0 and foresight_rc == 0, planner.output()[-2000:]


def test_the_planner_ignores_the_station_where_the_cell_has_none(ros_context, events):
    """The planner's callbacks, in this process: ignored without the parameters; with them,
    a part that does not decode or fails its checks is filed as absent under its stamp."""
    image = stow_messages(events[0], BASE + 200, 'x')['induct_side_image']
    side = serialized(image)
    node = PlannerNode(context=ros_context)
    try:
        node.part_callback('induct_side_image', Image, side)
        node.part_callback('dimensions', ItemDimensions, b'garbage')
        assert node.counts['ignored'] == 2 and node.sync.get(BASE + 200) is None
    finally:
        node.destroy_node()
    node = PlannerNode(context=ros_context, parameter_overrides=[
        Parameter('induct_side_camera', value=True), Parameter('item_dimensions', value=True)])
    try:
        nan = ItemDimensions(header=image.header, length_m=math.nan)
        node.part_callback('dimensions', ItemDimensions, serialized(nan))
        node.part_callback('induct_side_image', Image, side[:len(side) // 2])
        assert node.sync.get(BASE + 200) == {'dimensions': None, 'induct_side_image': None}
        assert node.counts['unusable_parts'] == 2 and node.counts['ignored'] == 0
        node.part_callback('induct_side_image', Image, b'\x07 unreadable')   # no stamp: dropped
        assert node.counts['unusable_parts'] == 2
    finally:
        node.destroy_node()
