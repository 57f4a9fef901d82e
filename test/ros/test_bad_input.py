# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node answers every malformed message and request clearly and keeps serving."""

import math
import os
import time

from forest_interfaces.msg import StowContext, StowIntent
from forest_interfaces.srv import PredictStow
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from forest_model.bag import iter_events
from forest_model.launch import NodeProcess, local_ros_env
from forest_ros import convert

from .collector import Collector

ROUNDS = 20   # every topic kind is sent this many times


def _intent(box=(0.1, 0.3, 0.3, 1.0), mode=0, sweep=(0.0, 0.0, 0.0, 0.0)):
    return StowIntent(mode=mode, placement_box=list(box), sweep_box=list(sweep))


@pytest.fixture(scope='module')
def event(sample_test_bag):
    return next(iter_events(sample_test_bag))


def _good_request(event, k=2) -> PredictStow.Request:
    return convert.predict_request(event, [event.intent] * k, steps=2, samples=1, seed=0)


def _bad_requests(event):
    """(what, request, text the answer must contain)."""
    cases = []

    def case(what, expect, **changes):
        req = _good_request(event)
        for key, value in changes.items():
            setattr(req, key, value)
        cases.append((what, req, expect))

    h, w = event.pre_labels.shape
    case('K = 0', 'K = 0', candidates=[])
    case('K too large', 'K = 17', candidates=[_intent()] * 17)
    case('NaN box', 'non-finite', candidates=[_intent((math.nan, 0.1, 0.2, 1.0))])
    case('box out of range', '[0, 1]', candidates=[_intent((0.1, 0.1, 1.7, 1.0))])
    case('inverted box', 'x1 < x2', candidates=[_intent((0.6, 0.1, 0.2, 1.0))])
    case('unknown mode', 'unknown mode', candidates=[_intent(mode=9)])
    case('sweep without sweep box', 'sweep_box', candidates=[_intent(mode=1)])
    case('wrong encoding', "encoding 'yuv422'",
         pre_image=Image(height=h, width=w, encoding='yuv422', step=2 * w, data=bytes(2 * w * h)))
    case('zero size', 'empty image', pre_image=Image(encoding='rgb8'))
    case('short data', 'data bytes',
         pre_image=Image(height=h, width=w, encoding='rgb8', step=3 * w, data=bytes(10)))
    case('mismatched mask size', 'pre_masks',
         pre_masks=convert.array_to_image(np.zeros((h // 2, w), np.uint16), 'mono16'))
    many = np.zeros((h, w), np.uint16)
    for i in range(20):
        many[:, i * (w // 20):(i + 1) * (w // 20)] = i + 1
    case('more items than slots', 'holds at most',
         pre_masks=convert.array_to_image(many, 'mono16'))
    case('empty induct tray', 'no item found',
         induct_image=convert.array_to_image(np.full((60, 60, 3), 90, np.uint8), 'rgb8'))
    case('too many steps', 'steps', steps=5000)
    case('too many samples', 'samples', samples=99)
    case('NaN bin width', 'bin_width_m', bin_width_m=math.nan)
    case('item mask wrong encoding', 'item_mask',
         item_mask=Image(height=4, width=4, encoding='rgb8', step=12, data=bytes(48)))
    return cases


def test_bad_input_gets_clear_errors_and_node_keeps_serving(ros_context, world_checkpoint,
                                                            event, tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    node = NodeProcess('foresight_node', {'model_path': str(world_checkpoint), 'steps': 2,
                                          'status_period_s': 0.5,
                                          # the flood below sends five contexts per round for
                                          # every image of a set, so a set's parts are taken
                                          # seconds apart on a loaded machine; this test is not
                                          # about expiry (test_sync.py is)
                                          'sync_timeout_s': 60.0},
                       env=env, log_path=tmp_path / 'foresight.log')
    collector = Collector(ros_context, 'bad_input_sender')
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        client = collector.predict_client()

        def call(req):
            return collector.call(client, req)

        # 1. Malformed requests: each answered success=false with a reason naming it.
        cases = _bad_requests(event)
        assert len(cases) >= 10
        for what, req, expect in cases:
            resp = call(req)
            assert not resp.success, what
            assert expect in resp.message, f'{what}: {resp.message!r}'

        # 2. Malformed topic messages: each gets a warning; none crashes the node.
        qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
        pubs = {name: collector.node.create_publisher(cls, name, qos) for name, cls in (
            ('stow/context', StowContext), ('stow/pre/image', Image),
            ('stow/pre/masks', Image), ('stow/induct/image', Image),
            ('stow/post/image', Image), ('stow/post/masks', Image))}
        assert collector.spin_until(
            lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 30)
        assert collector.wait_for_publishers(('forest/foresight',))
        h, w = event.pre_labels.shape
        sent = {}

        def send(kind, topic, msg, expect):
            pubs[topic].publish(msg)
            sent.setdefault(kind, [0, expect])[0] += 1
            time.sleep(0.01)

        for r in range(ROUNDS):
            stamp = convert.ns_to_stamp(10**18 + r)
            send('wrong encoding', 'stow/pre/image', Image(
                header=_hdr(stamp), height=h, width=w, encoding='32FC3', step=12 * w,
                data=bytes(12 * w * h)), "encoding '32FC3'")
            send('zero size', 'stow/pre/masks', Image(header=_hdr(stamp), encoding='mono16'),
                 'empty image')
            send('short data', 'stow/induct/image', Image(
                header=_hdr(stamp), height=8, width=8, encoding='rgb8', step=24,
                data=bytes(5)), 'data bytes')
            send('step too small', 'stow/post/image', Image(
                header=_hdr(stamp), height=8, width=8, encoding='rgb8', step=3,
                data=bytes(24)), 'step 3')
            for what, intent, expect in (
                    ('NaN box', _intent((math.nan, 0.1, 0.2, 1.0)), 'non-finite'),
                    ('out of range box', _intent((0.1, 0.1, 0.2, 3.0)), '[0, 1]'),
                    ('unknown mode', _intent(mode=4), 'unknown mode')):
                send(what, 'stow/context', StowContext(header=_hdr(stamp), stow_id='bad',
                                                       intent=intent), expect)
            send('empty stow id', 'stow/context', StowContext(
                header=_hdr(stamp), stow_id='', intent=_intent()), 'stow_id: empty')
            # post-stow images of a stow nobody announced
            post_stamp = convert.ns_to_stamp(11 * 10**17 + r)
            send('post without pre', 'stow/post/image',
                 convert.array_to_image(event.post_rgb, 'rgb8', _hdr(post_stamp)),
                 'without a pre-stow prediction')
            pubs['stow/post/masks'].publish(
                convert.array_to_image(event.post_labels, 'mono16', _hdr(post_stamp)))
            # a complete set whose masks do not fit the image
            mis_stamp = convert.ns_to_stamp(12 * 10**17 + r)
            pubs['stow/context'].publish(StowContext(
                header=_hdr(mis_stamp), stow_id=f'mismatch-{r}',
                intent=convert.intent_to_msg(event.intent), bin_width_m=event.bin_width_m,
                bin_height_m=event.bin_height_m))
            pubs['stow/induct/image'].publish(
                convert.array_to_image(event.induct_rgb, 'rgb8', _hdr(mis_stamp)))
            pubs['stow/pre/masks'].publish(
                convert.array_to_image(np.zeros((h + 3, w), np.uint16), 'mono16',
                                       _hdr(mis_stamp)))
            send('mismatched sizes', 'stow/pre/image',
                 convert.array_to_image(event.pre_rgb, 'rgb8', _hdr(mis_stamp)),
                 'differs from pre_image')
        total = sum(n for n, _ in sent.values())
        assert len(sent) >= 10 and total >= 200, sent

        def warnings_for(expect):   # topic warnings only, not the PredictStow ones above
            return sum(1 for line in node.output().splitlines()
                       if '[WARN]' in line and expect in line and 'PredictStow' not in line)

        def all_reported():
            return all(warnings_for(expect) >= n for n, expect in sent.values())
        collector.spin_until(all_reported, timeout=120)
        missing = {k: (warnings_for(e), n) for k, (n, e) in sent.items() if warnings_for(e) < n}
        assert not missing, f'(warnings, sent) per kind: {missing}\n{node.output()[-3000:]}'
        def failed_results():
            return [r for r in collector.messages['forest/foresight']
                    if r.stow_id.startswith('mismatch-')]
        collector.spin_until(lambda: len(failed_results()) >= ROUNDS, timeout=30)
        failed = failed_results()
        assert len(failed) == ROUNDS and not any(r.success for r in failed)
        assert all('differs from pre_image' in r.message for r in failed)
        assert 'dropped incomplete' not in node.output(), node.output()[-3000:]
        assert node.running(), node.output()[-3000:]

        # 3. Still serving: a valid request is answered correctly.
        resp = call(_good_request(event, k=3))
        assert resp.success, resp.message
        assert len(resp.results) == 3
        n_pre = len(np.setdiff1d(np.unique(event.pre_labels), [0]))
        for result in resp.results:
            assert len(result.slot_masks) == n_pre + 1
            assert (result.label_image.height, result.label_image.width) == (h, w)
        # An empty bin is a valid state, not an error.
        empty = _good_request(event, k=1)
        empty.pre_masks = convert.array_to_image(np.zeros((h, w), np.uint16), 'mono16')
        resp = call(empty)
        assert resp.success and len(resp.results[0].slot_masks) == 1, resp.message
        errors = collector.spin_until(
            lambda: int(collector.status_value('errors') or 0) >= total + len(cases), 10)
        assert errors, collector.status_value('errors')
    finally:
        collector.close()
        rc = node.stop()
    assert rc == 0, node.output()[-2000:]


def test_truncated_checkpoint_is_refused_clearly(world_checkpoint, tmp_path):
    truncated = tmp_path / 'truncated.pt'
    truncated.write_bytes(world_checkpoint.read_bytes()[:1000])
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    for path, expect in ((truncated, 'truncated'), (tmp_path / 'absent.pt', 'no such file')):
        node = NodeProcess('foresight_node', {'model_path': str(path)}, env=env,
                           log_path=tmp_path / f'{path.stem}.log')
        rc = node.wait(timeout=120)
        assert rc == 1, node.output()
        assert expect in node.output(), node.output()


def _hdr(stamp):
    from std_msgs.msg import Header
    return Header(stamp=stamp, frame_id='bin_camera')
