# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Pure conversions between ROS messages and forest_model records (numpy arrays, intents)."""

from __future__ import annotations

import math
import struct

from builtin_interfaces.msg import Time
from forest_interfaces.msg import ForesightResult, ItemDimensions, ItemProperties
from forest_interfaces.msg import StowIntent as StowIntentMsg
from forest_interfaces.srv import PredictStow
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from forest_model.bag.image import MAX_IMAGE_PIXELS, decode_image, encode_image
from forest_model.errors import InvalidInputError
from forest_model.online.engine import StowQuery
from forest_model.online.policy import item_fallback
from forest_model.types import (
    PROPERTY_NAMES,
    ItemProps,
    StowIntent,
    StowMode,
    check_dimensions,
    ns_to_sec_nanosec,
    stamp_to_ns,
)

__all__ = [
    'LABEL_ENCODINGS',
    'RGB_ENCODINGS',
    'decode_message',
    'decode_part',
    'dimensions_of',
    'dimensions_to_msg',
    'is_empty_image',
    'query_from_parts',
    'query_from_request',
    'result_msg',
    'raw_stamp_ns',
    'image_to_array',
    'array_to_image',
    'intent_from_msg',
    'intent_to_msg',
    'props_from_msg',
    'props_to_msg',
    'stamp_to_ns',
    'ns_to_stamp',
    'MAX_IMAGE_PIXELS',
    'predict_request',
]

def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return Time(sec=sec, nanosec=nanosec)


def raw_stamp_ns(data: bytes) -> int | None:
    """header.stamp of a serialized (CDR) message that starts with a std_msgs/Header, read
    from its first bytes without decoding the rest; None when they cannot be a stamp."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nanosec = struct.unpack('<iI' if data[1] == 1 else '>iI', data[4:12])
    return sec * 1_000_000_000 + nanosec if 0 <= nanosec < 1_000_000_000 else None


def decode_message(data: bytes, cls, *, topic: str):
    """Deserialize the bytes of a raw subscription; any failure is an InvalidInputError naming
    the topic, the byte count and (where readable) the stamp."""
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # noqa: BLE001 - rclpy raises RMWError, TypeError, Unicode...
        stamp = raw_stamp_ns(data)
        where = f' (stamp {stamp} as read from the raw header)' if stamp is not None else ''
        detail = str(exc).splitlines()[0][:200] if str(exc) else ''
        raise InvalidInputError(f'{topic}: cannot decode {len(data)} bytes as {cls.__name__}'
                                f'{where}: {type(exc).__name__} {detail}'.rstrip()) from exc


#: the encodings accepted for colour images and for label images.
RGB_ENCODINGS = ('rgb8', 'bgr8')
LABEL_ENCODINGS = ('mono16', 'mono8')


def decode_part(part: str, msg, *, max_pixels: int):
    """The value of one validated stow part (forest_model.online.tracker's parts): the
    context and outcome messages checked, images as arrays, the catalogue dimensions as
    ItemDimensions (None: not known). InvalidInputError names the field."""
    if part == 'dimensions':
        return dimensions_of(msg, field=part)
    if part == 'outcome':
        for name in ('lo_before_m', 'lo_after_m'):
            if not math.isfinite(getattr(msg, name)):
                raise InvalidInputError(f'{name}: not finite ({getattr(msg, name)})')
        return msg
    if part == 'context':
        if not msg.stow_id:
            raise InvalidInputError('stow_id: empty')
        intent_from_msg(msg.intent)   # validates the boxes now
        return msg
    encodings = RGB_ENCODINGS if part.endswith('image') else LABEL_ENCODINGS
    return image_to_array(msg, field=part, encodings=encodings, max_pixels=max_pixels)


def is_empty_image(msg: Image) -> bool:
    """Whether an optional image field of a request is left empty (no size, no data)."""
    return not (msg.height or msg.width or len(msg.data))


def query_from_request(request, *, max_pixels: int, bin_width_m: float,
                       bin_height_m: float) -> StowQuery:
    """The stow of a PredictStow request: its images decoded (at most max_pixels each; the
    item from item_mask when given, else from the induct station: the side image when given,
    the induct image, the catalogue dimensions when not all zero), the bin size of the request
    or the given one where it says 0. InvalidInputError names the field."""
    def image(msg, field, encodings):
        return image_to_array(msg, field=field, encodings=encodings, max_pixels=max_pixels)
    mask, side = request.item_mask, request.induct_side_image
    item_mask = None if is_empty_image(mask) else image(mask, 'item_mask', ('mono8',)) > 0
    return StowQuery(
        stow_id=request.stow_id,
        pre_rgb=image(request.pre_image, 'pre_image', RGB_ENCODINGS),
        pre_labels=image(request.pre_masks, 'pre_masks', LABEL_ENCODINGS),
        induct_rgb=image(request.induct_image, 'induct_image', RGB_ENCODINGS)
        if item_mask is None else None,
        item_mask=item_mask, props=props_from_msg(request.item),
        bin_width_m=float(request.bin_width_m) or bin_width_m,
        bin_height_m=float(request.bin_height_m) or bin_height_m,
        side_rgb=None if is_empty_image(side) else image(side, 'induct_side_image',
                                                         RGB_ENCODINGS),
        dimensions=dimensions_of(request.dimensions, field='dimensions'))


def query_from_parts(parts: dict) -> StowQuery:
    """The stow of a complete set of topic parts (decode_part's values first; an optional
    part of the induct station that is missing or filed as absent, None, is left out)."""
    context = parts['context'][0]
    side, dimensions = (parts.get(p, (None,))[0] for p in ('induct_side_image', 'dimensions'))
    return StowQuery(
        stow_id=context.stow_id, pre_rgb=parts['pre_image'][0],
        pre_labels=parts['pre_masks'][0], induct_rgb=parts['induct_image'][0],
        props=props_from_msg(context.item), bin_width_m=float(context.bin_width_m),
        bin_height_m=float(context.bin_height_m), side_rgb=side, dimensions=dimensions)


def result_msg(header: Header, stow_id: str, result, model: str,
               fallback: tuple[str, str] | None = None) -> ForesightResult:
    """A successful ForesightResult of an engine's Foresight; fallback: the (model,
    message) of a CP+G answer. The message also says when the item was read from a lesser
    view of the induct station than the stow gave (online.policy.item_fallback)."""
    msg = ForesightResult(header=header, stow_id=stow_id, success=True)
    msg.intent = intent_to_msg(result.intent)
    msg.slot_masks = [array_to_image(m.astype('uint8') * 255, 'mono8', header)
                      for m in result.slot_masks]
    msg.label_image = array_to_image(result.label_image, 'mono16', header)
    msg.new_item_probability = array_to_image(result.new_item_probability, '32FC1', header)
    msg.dlo_m, msg.dlo_geometric_m = float(result.dlo_m), float(result.dlo_geometric_m)
    msg.confidence, msg.latency_ms = float(result.confidence), float(result.latency_ms)
    msg.steps, msg.samples, msg.model = result.steps, result.samples, model
    if fallback is not None:
        msg.model, msg.message = fallback
    note = item_fallback(result)
    if note is not None:
        msg.message = f'{msg.message}; {note}' if msg.message else note
    return msg


def image_to_array(msg: Image, *, field: str, encodings: tuple[str, ...],
                   max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """Decode a sensor_msgs/Image into an array (forest_model.bag.image.decode_image).

    :param field: the name used in error messages (e.g. 'pre_image').
    :param encodings: the encodings accepted for this field.
    :param max_pixels: largest width x height accepted (the nodes' max_image_pixels).
    :raises InvalidInputError: wrong encoding, zero or inconsistent sizes, short data.
    """
    return decode_image(msg, field=field, encodings=encodings, max_pixels=max_pixels)


def array_to_image(array: np.ndarray, encoding: str, header: Header | None = None) -> Image:
    """Encode an array as a sensor_msgs/Image (little endian, tightly packed)."""
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width, msg.step, msg.data = encode_image(array, encoding)
    msg.encoding = encoding
    msg.is_bigendian = 0
    return msg


def intent_from_msg(msg: StowIntentMsg, *, field: str = 'intent') -> StowIntent:
    """forest_interfaces/StowIntent -> StowIntent (validated)."""
    try:
        mode = StowMode(int(msg.mode))
    except ValueError as exc:
        raise InvalidInputError(f'{field}.mode: unknown mode {msg.mode}') from exc
    try:
        sweep = list(msg.sweep_box) if mode == StowMode.SWEEP_INSERT else None
        return StowIntent(mode, tuple(msg.placement_box), sweep)
    except InvalidInputError as exc:
        raise InvalidInputError(f'{field}.{exc}') from exc


def intent_to_msg(intent: StowIntent) -> StowIntentMsg:
    """StowIntent -> forest_interfaces/StowIntent."""
    msg = StowIntentMsg(mode=int(intent.mode), placement_box=list(intent.placement_box))
    if intent.sweep_box is not None:
        msg.sweep_box = list(intent.sweep_box)
    return msg


def props_from_msg(msg: ItemProperties) -> ItemProps:
    return ItemProps(**{name: bool(getattr(msg, name)) for name in PROPERTY_NAMES})


def props_to_msg(props: ItemProps) -> ItemProperties:
    return ItemProperties(**{name: bool(getattr(props, name)) for name in PROPERTY_NAMES})


def dimensions_of(msg: ItemDimensions, *, field: str):
    """The catalogue dimensions of an ItemDimensions message (None: nothing known), checked
    as forest_model.bag.schema.dimensions_from_msg checks a bag's; InvalidInputError naming
    the field (e.g. 'dimensions.length_m')."""
    return check_dimensions(msg.length_m, msg.width_m, msg.height_m, msg.weight_kg, field)


def dimensions_to_msg(dimensions, header: Header | None = None,
                      stow_id: str = '') -> ItemDimensions:
    """forest_model.types.ItemDimensions (or None: not known) -> ItemDimensions."""
    msg = ItemDimensions(stow_id=stow_id)
    if header is not None:
        msg.header = header
    if dimensions is not None:
        for name, value in dimensions.as_message_fields().items():
            setattr(msg, name, value)
    return msg


def predict_request(event, intents, *, steps: int = 0, samples: int = 0,
                    seed: int = -1) -> PredictStow.Request:
    """A PredictStow request for the pre-stow state of a StowEvent and candidate intents
    (with the event's side image and catalogue dimensions where it has them)."""
    req = PredictStow.Request(stow_id=event.stow_id)
    req.pre_image = array_to_image(event.pre_rgb, 'rgb8')
    req.pre_masks = array_to_image(event.pre_labels, 'mono16')
    req.induct_image = array_to_image(event.induct_rgb, 'rgb8')
    if event.induct_side_rgb is not None:
        req.induct_side_image = array_to_image(event.induct_side_rgb, 'rgb8')
    req.dimensions = dimensions_to_msg(event.dimensions)
    req.item = props_to_msg(event.props)
    req.bin_width_m, req.bin_height_m = event.bin_width_m, event.bin_height_m
    req.candidates = [intent_to_msg(i) for i in intents]
    req.steps, req.samples, req.seed = int(steps), int(samples), int(seed)
    return req
