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


def _station_request():
    from forest_interfaces.srv import PredictStow

    request = PredictStow.Request(stow_id='s')
    request.pre_image = convert.array_to_image(np.zeros((6, 8, 3), np.uint8), 'rgb8')
    request.pre_masks = convert.array_to_image(np.zeros((6, 8), np.uint16), 'mono16')
    request.induct_image = convert.array_to_image(np.zeros((5, 5, 3), np.uint8), 'rgb8')
    return request


def test_a_request_without_side_image_or_dimensions_reads_as_before():
    query = convert.query_from_request(_station_request(), max_pixels=1000, bin_width_m=0.4,
                                       bin_height_m=0.3)
    assert query.side_rgb is None and query.dimensions is None and query.induct_rgb.shape == (
        5, 5, 3)


def test_a_requests_side_image_and_dimensions_are_decoded_and_checked():
    from forest_interfaces.msg import ItemDimensions

    request = _station_request()
    side = np.full((4, 7, 3), 30, np.uint8)
    side[1:3, 2:5] = 200
    request.induct_side_image = convert.array_to_image(side, 'bgr8')
    request.dimensions = ItemDimensions(length_m=0.2, width_m=0.1, height_m=0.05)
    query = convert.query_from_request(request, max_pixels=1000, bin_width_m=0.4,
                                       bin_height_m=0.3)
    assert np.array_equal(query.side_rgb, side)
    assert query.dimensions.edges_m == pytest.approx((0.2, 0.1, 0.05))
    for length, expect in ((math.nan, 'dimensions.length_m: expected a size >= 0'),
                           (-0.1, 'dimensions.length_m: expected a size >= 0'),
                           (10.0, 'dimensions.length_m: 10 is not a plausible item size')):
        request.dimensions.length_m = length
        with pytest.raises(InvalidInputError, match=expect):
            convert.query_from_request(request, max_pixels=1000, bin_width_m=0.4,
                                       bin_height_m=0.3)
    request.dimensions = ItemDimensions(length_m=0.2)
    with pytest.raises(InvalidInputError, match='dimensions: 1 of 3 edges'):
        convert.query_from_request(request, max_pixels=1000, bin_width_m=0.4,
                                   bin_height_m=0.3)
    request.dimensions = ItemDimensions()
    request.induct_side_image.encoding = 'mono8'
    with pytest.raises(InvalidInputError, match="induct_side_image: encoding 'mono8'"):
        convert.query_from_request(request, max_pixels=1000, bin_width_m=0.4,
                                   bin_height_m=0.3)
    request.induct_side_image = convert.array_to_image(np.zeros((40, 40, 3), np.uint8), 'rgb8')
    with pytest.raises(InvalidInputError, match='induct_side_image.*max_image_pixels = 1000'):
        convert.query_from_request(request, max_pixels=1000, bin_width_m=0.4,
                                   bin_height_m=0.3)


def test_topic_parts_fill_the_side_image_and_dimensions_when_present():
    from forest_interfaces.msg import ItemDimensions, StowContext

    from forest_model.online.serving import Filed

    parts = {'context': Filed(StowContext(stow_id='t')), 'pre_image': Filed('pre'),
             'pre_masks': Filed('masks'), 'induct_image': Filed('induct')}
    query = convert.query_from_parts(parts)
    assert query.side_rgb is None and query.dimensions is None
    dims = convert.decode_part('dimensions', ItemDimensions(length_m=0.3, width_m=0.2,
                                                            height_m=0.1, weight_kg=2.0),
                               max_pixels=10)
    query = convert.query_from_parts({**parts, 'induct_side_image': Filed('side'),
                                      'dimensions': Filed(dims)})
    assert query.side_rgb == 'side' and query.dimensions.weight_kg == pytest.approx(2.0)
    query = convert.query_from_parts({**parts, 'induct_side_image': Filed(None),
                                      'dimensions': Filed(None)})   # filed as absent
    assert query.side_rgb is None and query.dimensions is None
    assert convert.decode_part('dimensions', ItemDimensions(), max_pixels=10) is None
    with pytest.raises(InvalidInputError, match='dimensions.weight_kg'):
        convert.decode_part('dimensions', ItemDimensions(weight_kg=900.0), max_pixels=10)
    # and back: an event's dimensions as the message
    back = convert.dimensions_to_msg(dims, stow_id='t')
    assert (back.stow_id, back.length_m, back.weight_kg) == ('t', pytest.approx(0.3),
                                                            pytest.approx(2.0))
    assert convert.dimensions_to_msg(None).length_m == 0.0


def test_a_result_read_from_a_lesser_view_says_so():
    from forest_model.online.engine import Foresight

    def result(source, warnings):
        return Foresight(intent=StowIntent(StowMode.DIRECT_INSERT, (0.1, 0.2, 0.3, 1.0)),
                         slot_masks=np.zeros((1, 2, 2), bool),
                         label_image=np.zeros((2, 2), np.uint16),
                         new_item_probability=np.zeros((2, 2), np.float32), slots_model=None,
                         pre_slots_model=None, item_model=None, dlo_m=0.0, dlo_geometric_m=0.0,
                         confidence=0.5, latency_ms=1.0, steps=1, samples=1,
                         item_source=source, item_warnings=warnings)

    from std_msgs.msg import Header

    plain = convert.result_msg(Header(), 's', result('side', ()), 'm')
    assert plain.message == ''
    fell = convert.result_msg(Header(), 's', result('top', ('induct_side_image: no item',)),
                              'm')
    assert fell.message == 'item read from the top view: induct_side_image: no item'
    both = convert.result_msg(Header(), 's', result('top+dimensions', ('x',)), 'm',
                              fallback=('cp+g', 'answered from cp+g'))
    assert both.message == ('answered from cp+g; item read from the top view and the '
                            'catalogue edges: x')
