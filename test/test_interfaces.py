# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""forest_interfaces messages survive a CDR round trip through rclpy's serializer."""

from forest_interfaces.msg import ForesightResult, StowContext, StowIntent
from forest_interfaces.srv import PredictStow
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image


def _image(height, width, encoding, channels, itemsize):
    img = Image()
    img.height, img.width, img.encoding = height, width, encoding
    img.step = width * channels * itemsize
    img.data = np.arange(height * img.step, dtype=np.uint8).tobytes()
    return img


def test_stow_context_round_trip():
    msg = StowContext()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000, 123
    msg.stow_id, msg.bin_id = 'stow-000042', 'bin-7'
    msg.intent.mode = StowIntent.MODE_SWEEP_INSERT
    msg.intent.placement_box = [0.1, 0.2, 0.3, 0.9]
    msg.intent.sweep_box = [0.3, 0.1, 0.6, 1.0]
    msg.item.round, msg.item.fragile = True, True
    msg.bin_width_m, msg.bin_height_m = 0.45, 0.3
    back = deserialize_message(serialize_message(msg), StowContext)
    # float32 fields are rounded once; a second round trip is exact. (Bytes are not compared:
    # CDR padding bytes are not defined.)
    assert deserialize_message(serialize_message(back), StowContext) == back
    assert back.stow_id == 'stow-000042' and back.header.stamp.nanosec == 123
    assert back.intent.mode == 1 and back.item.round and not back.item.rigid
    np.testing.assert_allclose(back.intent.sweep_box, [0.3, 0.1, 0.6, 1.0], rtol=1e-6)


def test_foresight_result_with_images_round_trip():
    msg = ForesightResult()
    msg.stow_id, msg.success, msg.message = 's1', True, ''
    msg.slot_masks = [_image(8, 12, 'mono8', 1, 1) for _ in range(3)]
    msg.label_image = _image(8, 12, 'mono16', 1, 2)
    msg.new_item_probability = _image(8, 12, '32FC1', 1, 4)
    msg.dlo_m, msg.dlo_geometric_m, msg.confidence, msg.latency_ms = -0.05, -0.04, 0.8, 120.0
    back = deserialize_message(serialize_message(msg), ForesightResult)
    assert deserialize_message(serialize_message(back), ForesightResult) == back
    assert abs(back.dlo_m - -0.05) < 1e-7 and back.slot_masks[2].encoding == 'mono8'
    assert len(back.slot_masks) == 3
    assert bytes(back.label_image.data) == bytes(msg.label_image.data)


def test_predict_stow_request_and_response_round_trip():
    req = PredictStow.Request()
    req.stow_id = 's2'
    req.pre_image = _image(16, 24, 'rgb8', 3, 1)
    req.pre_masks = _image(16, 24, 'mono16', 1, 2)
    req.induct_image = _image(10, 10, 'rgb8', 3, 1)
    req.candidates = [StowIntent(mode=0, placement_box=[0.1 * k, 0.1, 0.1 * k + 0.1, 1.0])
                      for k in range(8)]
    req.steps, req.samples, req.seed = 10, 2, -1
    back = deserialize_message(serialize_message(req), PredictStow.Request)
    assert back == req and len(back.candidates) == 8 and back.seed == -1

    resp = PredictStow.Response(success=False, message='K = 0: no candidates')
    resp.results = [ForesightResult(stow_id='s2')]
    assert deserialize_message(serialize_message(resp), PredictStow.Response) == resp
