# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Message <-> array conversions, including every malformed-image case."""

import math

from forest_interfaces.msg import StowIntent as StowIntentMsg
import numpy as np
import pytest
from sensor_msgs.msg import Image

from forest_model.errors import InvalidInputError
from forest_model.types import ItemProps, StowIntent, StowMode
from forest_ros import convert


@pytest.mark.parametrize('encoding,array', [
    ('rgb8', np.random.default_rng(0).integers(0, 255, (5, 7, 3), dtype=np.uint8)),
    ('mono8', np.arange(35, dtype=np.uint8).reshape(5, 7)),
    ('mono16', np.arange(35, dtype=np.uint16).reshape(5, 7) * 1000),
    ('32FC1', np.linspace(0, 1, 35, dtype=np.float32).reshape(5, 7)),
])
def test_image_round_trip(encoding, array):
    msg = convert.array_to_image(array, encoding)
    assert msg.step == 7 * array.itemsize * (3 if array.ndim == 3 else 1)
    back = convert.image_to_array(msg, field='x', encodings=(encoding,))
    assert back.dtype == array.dtype and np.array_equal(back, array)


def test_bgr_is_returned_as_rgb_and_padded_rows_are_cropped():
    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[..., 0] = 200                                  # red
    msg = convert.array_to_image(rgb, 'bgr8')
    assert bytes(msg.data)[:3] == bytes([0, 0, 200])   # stored as BGR
    assert np.array_equal(convert.image_to_array(msg, field='x', encodings=('bgr8',)), rgb)
    padded = Image(height=2, width=3, encoding='mono8', step=4,
                   data=bytes([1, 2, 3, 0, 4, 5, 6, 0]))
    assert convert.image_to_array(padded, field='x', encodings=('mono8',)).tolist() == [
        [1, 2, 3], [4, 5, 6]]


def test_big_endian_mono16():
    values = np.array([[1, 258]], dtype='>u2')
    msg = Image(height=1, width=2, encoding='mono16', is_bigendian=1, step=4,
                data=values.tobytes())
    assert convert.image_to_array(msg, field='x', encodings=('mono16',)).tolist() == [[1, 258]]


@pytest.mark.parametrize('msg,expect', [
    (Image(height=2, width=2, encoding='yuv422', step=4, data=bytes(8)), "encoding 'yuv422'"),
    (Image(encoding='rgb8'), 'empty image'),
    (Image(height=2, width=2, encoding='rgb8', step=5, data=bytes(12)), 'step 5'),
    (Image(height=2, width=2, encoding='rgb8', step=6, data=bytes(7)), '7 data bytes'),
    (Image(height=1, width=1, encoding='32FC1', step=4,
           data=np.array([np.nan], np.float32).tobytes()), 'non-finite'),
    (Image(height=5000, width=5000, encoding='mono8', step=5000), 'too large'),
])
def test_malformed_images_name_the_problem(msg, expect):
    with pytest.raises(InvalidInputError, match='pre_image') as info:
        convert.image_to_array(msg, field='pre_image', encodings=('rgb8', 'mono8', '32FC1'))
    assert expect in str(info.value)


def test_intent_round_trip_and_validation():
    intent = StowIntent(StowMode.SWEEP_INSERT, (0.1, 0.2, 0.3, 1.0), (0.1, 0.3, 0.6, 1.0))
    back = convert.intent_from_msg(convert.intent_to_msg(intent))
    assert back.mode == intent.mode
    np.testing.assert_allclose(back.placement_box, intent.placement_box, atol=1e-7)
    np.testing.assert_allclose(back.sweep_box, intent.sweep_box, atol=1e-7)
    direct = convert.intent_from_msg(StowIntentMsg(mode=0, placement_box=[0.1, 0.2, 0.3, 1.0],
                                                   sweep_box=[math.nan] * 4))
    assert direct.sweep_box is None        # ignored for direct inserts
    for bad, expect in ((StowIntentMsg(mode=3, placement_box=[0.1, 0.2, 0.3, 1.0]), 'mode'),
                        (StowIntentMsg(mode=0, placement_box=[0.5, 0.2, 0.3, 1.0]), 'x1 < x2'),
                        (StowIntentMsg(mode=1, placement_box=[0.1, 0.2, 0.3, 1.0],
                                       sweep_box=[0.1, 0.2, 0.3, 1.5]), 'sweep_box')):
        with pytest.raises(InvalidInputError, match=expect):
            convert.intent_from_msg(bad, field='candidates[2]')


def test_props_and_stamps():
    props = ItemProps(rigid=False, round=True, fragile=True)
    assert convert.props_from_msg(convert.props_to_msg(props)) == props
    ns = 1_700_000_000_123_456_789
    assert convert.stamp_to_ns(convert.ns_to_stamp(ns)) == ns


def test_decode_message_turns_every_failure_into_a_named_error():
    from forest_interfaces.msg import StowContext, StowOutcome
    from rclpy.serialization import serialize_message

    ctx = StowContext(stow_id='s')
    ctx.header.stamp = convert.ns_to_stamp(1_234_000_000_005)
    data = serialize_message(ctx)
    assert convert.decode_message(data, StowContext, topic='/stow/context').stow_id == 's'
    assert convert.raw_stamp_ns(data) == 1_234_000_000_005
    for bad in (data[:10], b'\x00\x01\x00\x00garb', bytes(range(8)),
                serialize_message(StowOutcome(stow_id='x' * 50))[:30]):
        with pytest.raises(InvalidInputError, match='/stow/context: cannot decode') as info:
            convert.decode_message(bad, StowContext, topic='/stow/context')
        assert f'{len(bad)} bytes' in str(info.value)
    with pytest.raises(InvalidInputError, match='stamp 1234000000005 as read'):
        convert.decode_message(data[:14], StowContext, topic='/stow/context')
    assert convert.raw_stamp_ns(b'\x07garbage-garbage') is None


def test_image_pixel_limit_names_the_parameter():
    msg = convert.array_to_image(np.zeros((20, 30), np.uint16), 'mono16')
    assert convert.image_to_array(msg, field='f', encodings=('mono16',), max_pixels=600).shape \
        == (20, 30)
    with pytest.raises(InvalidInputError, match='600 pixels, max_image_pixels = 599'):
        convert.image_to_array(msg, field='f', encodings=('mono16',), max_pixels=599)
