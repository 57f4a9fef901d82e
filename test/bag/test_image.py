# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The one Image codec (forest_model.bag.image): round trips and the errors it names."""

from types import SimpleNamespace

import numpy as np
import pytest

from forest_model.bag.image import decode_image, encode_image
from forest_model.errors import InvalidInputError


def _msg(array, kind, **changes):
    h, w, step, data = encode_image(array, kind)
    fields = dict(height=h, width=w, step=step, data=data, encoding=kind, is_bigendian=0)
    return SimpleNamespace(**{**fields, **changes})


@pytest.mark.parametrize('encoding,array', [
    ('rgb8', np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)),
    ('bgr8', np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)),
    ('mono8', np.arange(6, dtype=np.uint8).reshape(2, 3)),
    ('mono16', np.array([[1, 65535, 258]], dtype=np.uint16)),
    ('32FC1', np.array([[0.5, -2.0]], dtype=np.float32)),
])
def test_round_trip(encoding, array):
    back = decode_image(_msg(array, encoding), field='x')
    assert back.dtype == array.dtype and np.array_equal(back, array)


def test_big_endian_and_padded_rows_decode():
    labels = np.array([[1, 258], [513, 7]], dtype=np.uint16)
    rows = labels.astype('>u2').view(np.uint8).reshape(2, 4)
    padded = np.concatenate([rows, np.zeros((2, 2), np.uint8)], axis=1)     # step 6 > 4
    msg = SimpleNamespace(height=2, width=2, step=6, data=padded.tobytes(), encoding='mono16',
                          is_bigendian=1)
    assert np.array_equal(decode_image(msg, field='x'), labels)


@pytest.mark.parametrize('changes,match', [
    ({'encoding': 'yuv422'}, 'encoding'),
    ({'step': 2}, 'step'),
    ({'data': b'\x00' * 5}, 'data bytes'),
    ({'height': 0}, 'empty'),
])
def test_bad_images_name_the_problem(changes, match):
    msg = _msg(np.zeros((2, 3, 3), np.uint8), 'rgb8', **changes)
    with pytest.raises(InvalidInputError, match=match):
        decode_image(msg, field='pre_image', encodings=('rgb8',))


def test_limits():
    with pytest.raises(InvalidInputError, match='too large'):
        decode_image(_msg(np.zeros((4, 4), np.uint8), 'mono8'), field='x', max_pixels=15)
    with pytest.raises(InvalidInputError, match='non-finite'):
        decode_image(_msg(np.array([[np.nan]], np.float32), '32FC1'), field='x')
    with pytest.raises(InvalidInputError, match='3-D'):
        encode_image(np.zeros((2, 2), np.uint8), 'rgb8')
