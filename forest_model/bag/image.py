# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The one sensor_msgs/Image codec: bags (rosbags messages) and nodes (rclpy messages) alike.

Works on any object with the Image fields (height, width, encoding, is_bigendian, step,
data); arrays are H x W (mono) or H x W x 3 (RGB; bgr8 is converted on the way in and out).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from forest_model.errors import InvalidInputError

__all__ = ['ENCODINGS', 'MAX_IMAGE_PIXELS', 'decode_image', 'encode_image']

#: encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[type, int]] = {
    'rgb8': (np.uint8, 3),
    'bgr8': (np.uint8, 3),
    'mono8': (np.uint8, 1),
    'mono16': (np.uint16, 1),
    '32FC1': (np.float32, 1),
}
#: Largest image accepted (pixels): bounds memory per message.
MAX_IMAGE_PIXELS = 4096 * 4096


def decode_image(msg: Any, *, field: str, encodings: Sequence[str] = tuple(ENCODINGS),
                 max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """Decode an Image message into an array (native byte order, contiguous).

    :param field: the name used in error messages (e.g. 'pre_image' or a topic).
    :param encodings: the encodings accepted for this field.
    :param max_pixels: largest width x height accepted (the nodes' max_image_pixels).
    :raises InvalidInputError: wrong encoding, zero or inconsistent sizes, short data,
        non-finite floats.
    """
    if msg.encoding not in encodings:
        raise InvalidInputError(
            f'{field}: encoding {msg.encoding!r} not accepted (expected one of '
            f'{tuple(encodings)})')
    height, width = int(msg.height), int(msg.width)
    if height <= 0 or width <= 0:
        raise InvalidInputError(f'{field}: empty image ({width}x{height})')
    limit = min(int(max_pixels), MAX_IMAGE_PIXELS)
    if height * width > limit:
        raise InvalidInputError(f'{field}: image too large: {width}x{height} = '
                                f'{width * height} pixels, max_image_pixels = {limit}')
    dtype, channels = ENCODINGS[msg.encoding]
    itemsize = np.dtype(dtype).itemsize
    row = width * channels * itemsize
    step = int(msg.step)
    if step < row:
        raise InvalidInputError(f'{field}: step {step} < width*channels*bytes = {row}')
    data = msg.data if isinstance(msg.data, (bytes, np.ndarray)) else bytes(msg.data)
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes) \
        else np.asarray(data, dtype=np.uint8).reshape(-1)
    if buf.size < step * height:
        raise InvalidInputError(f'{field}: {buf.size} data bytes for {height} rows of step '
                                f'{step} (need {step * height})')
    rows = buf[:step * height].reshape(height, step)[:, :row]
    order = '>' if msg.is_bigendian else '<'
    pixels = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order))
    array = pixels.reshape(height, width, channels) if channels > 1 else pixels.reshape(
        height, width)
    array = np.ascontiguousarray(array.astype(dtype))              # native byte order
    if msg.encoding == 'bgr8':
        array = np.ascontiguousarray(array[:, :, ::-1])
    if array.dtype == np.float32 and not np.all(np.isfinite(array)):
        raise InvalidInputError(f'{field}: non-finite pixel values')
    return array


def encode_image(array: np.ndarray, encoding: str) -> tuple[int, int, int, bytes]:
    """An array as Image fields (height, width, step, data): little endian, tightly packed.

    :raises InvalidInputError: an unknown encoding or an array of the wrong rank.
    """
    if encoding not in ENCODINGS:
        raise InvalidInputError(f'encoding: {encoding!r} not one of {tuple(ENCODINGS)}')
    dtype, channels = ENCODINGS[encoding]
    array = np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder('<'))
    expected_ndim = 3 if channels > 1 else 2
    if array.ndim != expected_ndim or (channels > 1 and array.shape[2] != channels):
        raise InvalidInputError(f'{encoding}: expected a {expected_ndim}-D array, got '
                                f'{array.shape}')
    if encoding == 'bgr8':
        array = np.ascontiguousarray(array[:, :, ::-1])
    height, width = int(array.shape[0]), int(array.shape[1])
    return height, width, width * channels * array.dtype.itemsize, array.tobytes()
