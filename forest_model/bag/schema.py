# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The ARMBench-as-bag schema: topics, types and StowEvent <-> message conversion."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from forest_model.bag.image import decode_image, encode_image
from forest_model.errors import BagFormatError, InvalidInputError
from forest_model.types import (
    PROPERTY_NAMES,
    GroundTruth,
    ItemDimensions,
    ItemProps,
    StowBranch,
    StowEvent,
    StowIntent,
    check_dimensions,
    ns_to_sec_nanosec,
    stamp_to_ns,
)

__all__ = [
    'BIN_FRAME',
    'EVENT_TOPICS',
    'MEASUREMENT_TOPICS',
    'INDUCT_FRAME',
    'INDUCT_SIDE_FRAME',
    'OPTIONAL_TOPICS',
    'POST_PHASE_TOPICS',
    'PRE_PHASE_TOPICS',
    'STOW_DURATION_NS',
    'TOPICS',
    'PodBin',
    'PodStowRecord',
    'Topic',
    'event_from_messages',
    'event_to_messages',
    'dimensions_from_msg',
    'image_from_msg',
    'image_to_msg',
    'pod_stow_from_message',
    'pod_stow_to_message',
    'stamp_of',
]

#: Default log-time offset of the post-phase messages after the event stamp.
STOW_DURATION_NS = 10_000_000_000
BIN_FRAME = 'bin_camera'
INDUCT_FRAME = 'induct_camera'
INDUCT_SIDE_FRAME = 'induct_side_camera'

_IMAGE = 'sensor_msgs/msg/Image'


@dataclass(frozen=True)
class Topic:
    """One topic of the schema."""

    name: str
    msgtype: str
    post_phase: bool
    #: a part of a stow event (iter_events); False: a topic of its own (pod stows)
    event: bool = True
    #: a part that a cell may not have (the induct station's side camera, catalogue
    #: dimensions): an event reads without it (iter_events does not wait for it); the nodes
    #: wait for it where their parameters say the cell has it.
    optional: bool = False


#: The contract (bags/README.md): key -> topic. '/pod/stow', '/stow/branch' and the induct
#: station's optional parts may be absent: a bag without them reads as before; '/pod/stow'
#: messages are no part of any stow event.
TOPICS: dict[str, Topic] = {
    'context': Topic('/stow/context', 'forest_interfaces/msg/StowContext', False),
    'pre_image': Topic('/stow/pre/image', _IMAGE, False),
    'pre_masks': Topic('/stow/pre/masks', _IMAGE, False),
    'induct_image': Topic('/stow/induct/image', _IMAGE, False),
    'induct_side_image': Topic('/stow/induct/side_image', _IMAGE, False, optional=True),
    'dimensions': Topic('/stow/induct/dimensions', 'forest_interfaces/msg/ItemDimensions',
                        False, optional=True),
    'post_image': Topic('/stow/post/image', _IMAGE, True),
    'post_masks': Topic('/stow/post/masks', _IMAGE, True),
    'outcome': Topic('/stow/outcome', 'forest_interfaces/msg/StowOutcome', True),
    'ground_truth': Topic('/stow/ground_truth', 'forest_interfaces/msg/StowGroundTruth', True),
    'branch': Topic('/stow/branch', 'forest_interfaces/msg/StowBranch', True),
    'pod_stow': Topic('/pod/stow', 'forest_interfaces/msg/PodStow', False, event=False),
}
#: the topics of a stow event.
EVENT_TOPICS = tuple(t.name for t in TOPICS.values() if t.event)
PRE_PHASE_TOPICS = tuple(t.name for t in TOPICS.values() if t.event and not t.post_phase)
#: the parts of an event a cell may not have.
OPTIONAL_TOPICS = tuple(t.name for t in TOPICS.values() if t.optional)
POST_PHASE_TOPICS = tuple(t.name for t in TOPICS.values() if t.post_phase)
#: Measurement data of simulator bags (the true identities, where a branch stands among its
#: state's alternatives): no node subscribes to them, so a replay waits for nobody there.
MEASUREMENT_TOPICS = (TOPICS['ground_truth'].name, TOPICS['branch'].name)
_KEY_OF = {t.name: k for k, t in TOPICS.items() if t.event}


def _header(store, stamp_ns: int, frame_id: str):
    t = store.types
    sec, nanosec = ns_to_sec_nanosec(stamp_ns)
    stamp = t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)
    return t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)


def stamp_of(msg: Any) -> int:
    """Return header.stamp of a message in nanoseconds."""
    return stamp_to_ns(msg.header.stamp)


def image_to_msg(store: Any, image: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """HxWx3 uint8 -> rgb8 Image, HxW uint16 -> mono16 Image (bag/image.py, little endian)."""
    if image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3:
        encoding = 'rgb8'
    elif image.dtype == np.uint16 and image.ndim == 2:
        encoding = 'mono16'
    else:
        raise BagFormatError(f'image: unsupported dtype/shape {image.dtype} {image.shape}')
    h, w, step, data = encode_image(image, encoding)
    return store.types[_IMAGE](
        header=_header(store, stamp_ns, frame_id), height=h, width=w, encoding=encoding,
        is_bigendian=0, step=step, data=np.frombuffer(data, dtype=np.uint8))


def image_from_msg(msg: Any, topic: str = 'image') -> np.ndarray:
    """Inverse of image_to_msg (also accepts mono8 and bgr8); BagFormatError naming the topic."""
    try:
        return decode_image(msg, field=topic, encodings=('rgb8', 'bgr8', 'mono8', 'mono16'))
    except InvalidInputError as exc:
        raise BagFormatError(str(exc)) from exc


def event_to_messages(store: Any, event: StowEvent, *,
                      duration_ns: int = STOW_DURATION_NS) -> list[tuple[str, str, Any, int]]:
    """Return (topic, msgtype, message, log_time_ns) for every message of one event."""
    t = store.types
    stamp = int(event.stamp_ns)
    hdr = _header(store, stamp, BIN_FRAME)
    intent = t['forest_interfaces/msg/StowIntent'](
        mode=int(event.intent.mode),
        placement_box=np.asarray(event.intent.placement_box, dtype=np.float32),
        sweep_box=np.asarray(event.intent.sweep_box or (0, 0, 0, 0), dtype=np.float32))
    item = t['forest_interfaces/msg/ItemProperties'](
        **{n: bool(getattr(event.props, n)) for n in PROPERTY_NAMES})
    out: list[tuple[str, Any, int]] = [
        ('context', t['forest_interfaces/msg/StowContext'](
            header=hdr, stow_id=event.stow_id, bin_id=event.bin_id, intent=intent, item=item,
            bin_width_m=float(event.bin_width_m), bin_height_m=float(event.bin_height_m)),
         stamp),
        ('pre_image', image_to_msg(store, event.pre_rgb, stamp, BIN_FRAME), stamp)]
    if event.pre_labels is not None:
        out.append(('pre_masks', image_to_msg(store, event.pre_labels, stamp, BIN_FRAME), stamp))
    out.append(('induct_image', image_to_msg(store, event.induct_rgb, stamp, INDUCT_FRAME),
                stamp))
    if event.induct_side_rgb is not None:
        out.append(('induct_side_image', image_to_msg(store, event.induct_side_rgb, stamp,
                                                      INDUCT_SIDE_FRAME), stamp))
    if event.dimensions is not None:
        out.append(('dimensions', t['forest_interfaces/msg/ItemDimensions'](
            header=_header(store, stamp, INDUCT_FRAME), stow_id=event.stow_id,
            **event.dimensions.as_message_fields()), stamp))
    post = stamp + duration_ns
    if event.post_rgb is not None:
        out.append(('post_image', image_to_msg(store, event.post_rgb, stamp, BIN_FRAME), post))
        if event.post_labels is not None:
            out.append(('post_masks', image_to_msg(store, event.post_labels, stamp, BIN_FRAME),
                        post))
        out.append(('outcome', t['forest_interfaces/msg/StowOutcome'](
            header=hdr, stow_id=event.stow_id, bin_id=event.bin_id, success=bool(event.success),
            lo_before_m=float(event.lo_before_m), lo_after_m=float(event.lo_after_m)), post))
        gt = event.ground_truth
        if gt is not None:
            out.append(('ground_truth', t['forest_interfaces/msg/StowGroundTruth'](
                header=hdr, stow_id=event.stow_id,
                post_label_of_pre=np.asarray(gt.post_label_of_pre, dtype=np.uint16),
                new_item_post_label=int(gt.new_item_post_label)), post))
        br = event.branch
        if br is not None:
            out.append(('branch', t['forest_interfaces/msg/StowBranch'](
                header=hdr, stow_id=event.stow_id, group_id=br.group_id, branch=int(br.index),
                count=int(br.count), repeat_success=bool(br.repeat_success),
                repeat_lo_after_m=float(br.repeat_lo_after_m)), post))
    return [(TOPICS[k].name, TOPICS[k].msgtype, m, lt) for k, m, lt in out]


def event_from_messages(msgs: dict[str, Any]) -> StowEvent:
    """Build a StowEvent from topic -> deserialized message of one stamp.

    Requires context, pre image and induct image; post-phase fields are None when missing.
    An unusable optional part (a side image that does not decode, implausible dimensions)
    costs only that part: it is left out and ``extras['dropped']`` names why.
    """
    by_key = {_KEY_OF[k]: v for k, v in msgs.items() if k in _KEY_OF}
    for key in ('context', 'pre_image', 'induct_image'):
        if key not in by_key:
            stamp = stamp_of(next(iter(msgs.values()))) if msgs else -1
            raise BagFormatError(f'event at stamp {stamp}: missing {TOPICS[key].name}')
    ctx = by_key['context']
    intent = StowIntent.from_vector(
        [ctx.intent.mode, *[float(v) for v in ctx.intent.placement_box],
         *[float(v) for v in ctx.intent.sweep_box]])
    props = ItemProps(**{n: bool(getattr(ctx.item, n)) for n in PROPERTY_NAMES})

    def img(key):
        return image_from_msg(by_key[key], TOPICS[key].name) if key in by_key else None

    outcome = by_key.get('outcome')
    gt_msg = by_key.get('ground_truth')
    gt = None if gt_msg is None else GroundTruth(
        post_label_of_pre=np.asarray(gt_msg.post_label_of_pre, dtype=np.uint16).copy(),
        new_item_post_label=int(gt_msg.new_item_post_label))
    dropped: list[str] = []
    side = _optional(dropped, lambda: img('induct_side_image'))
    dims = _optional(dropped, lambda: dimensions_from_msg(by_key['dimensions'])
                     if 'dimensions' in by_key else None)
    return StowEvent(
        stow_id=ctx.stow_id, bin_id=ctx.bin_id, stamp_ns=stamp_of(ctx), intent=intent,
        props=props, bin_width_m=float(ctx.bin_width_m), bin_height_m=float(ctx.bin_height_m),
        pre_rgb=img('pre_image'), post_rgb=img('post_image'), induct_rgb=img('induct_image'),
        pre_labels=img('pre_masks'), post_labels=img('post_masks'),
        success=bool(outcome.success) if outcome is not None else True,
        lo_before_m=float(outcome.lo_before_m) if outcome is not None else float('nan'),
        lo_after_m=float(outcome.lo_after_m) if outcome is not None else float('nan'),
        ground_truth=gt, branch=_branch(by_key.get('branch'), ctx.stow_id),
        induct_side_rgb=side, dimensions=dims, extras={'dropped': dropped} if dropped else {})


def _optional(dropped: list[str], read):
    try:
        return read()
    except (BagFormatError, InvalidInputError) as exc:
        dropped.append(str(exc))
        return None


def dimensions_from_msg(msg: Any) -> ItemDimensions | None:
    """The ItemDimensions of an ItemDimensions message (None: nothing known);
    InvalidInputError naming the field of an implausible one."""
    return check_dimensions(msg.length_m, msg.width_m, msg.height_m, msg.weight_kg,
                            TOPICS['dimensions'].name)


def _branch(msg: Any, stow_id: str) -> StowBranch | None:
    """The StowBranch of a /stow/branch message; BagFormatError when it contradicts itself."""
    if msg is None:
        return None
    index, count = int(msg.branch), int(msg.count)
    if not msg.group_id or not 0 <= index < count:
        raise BagFormatError(f'{TOPICS["branch"].name} of {stow_id!r}: branch {index} of '
                             f'{count} in group {msg.group_id!r} (need 0 <= branch < count and '
                             'a group id)')
    if msg.stow_id != stow_id:
        raise BagFormatError(f'{TOPICS["branch"].name}: stow_id {msg.stow_id!r} differs from the '
                             f"context's {stow_id!r}")
    return StowBranch(str(msg.group_id), index, count, bool(msg.repeat_success),
                      float(msg.repeat_lo_after_m))


@dataclass
class PodBin:
    """One bin of a pod stow, as its camera sees it before the stow."""

    bin_id: str
    pre_rgb: np.ndarray        # (H, W, 3) uint8
    pre_labels: np.ndarray     # (H, W) uint16
    bin_width_m: float
    bin_height_m: float


@dataclass
class PodStowRecord:
    """One item to stow into one of a pod's bins (a /pod/stow message)."""

    stow_id: str
    pod_id: str
    stamp_ns: int
    induct_rgb: np.ndarray     # (h, w, 3) uint8
    props: ItemProps
    bins: list[PodBin]


def pod_stow_to_message(store: Any, pod: PodStowRecord) -> tuple[str, str, Any, int]:
    """(topic, msgtype, message, log_time_ns) of one pod stow (log time = its stamp)."""
    t = store.types
    stamp = int(pod.stamp_ns)
    bins = [t['forest_interfaces/msg/BinState'](
        bin_id=b.bin_id, pre_image=image_to_msg(store, b.pre_rgb, stamp, BIN_FRAME),
        pre_masks=image_to_msg(store, b.pre_labels, stamp, BIN_FRAME),
        bin_width_m=float(b.bin_width_m), bin_height_m=float(b.bin_height_m))
        for b in pod.bins]
    item = t['forest_interfaces/msg/ItemProperties'](
        **{n: bool(getattr(pod.props, n)) for n in PROPERTY_NAMES})
    topic = TOPICS['pod_stow']
    msg = t[topic.msgtype](
        header=_header(store, stamp, BIN_FRAME), stow_id=pod.stow_id, pod_id=pod.pod_id,
        induct_image=image_to_msg(store, pod.induct_rgb, stamp, INDUCT_FRAME), item=item,
        bins=bins)
    return topic.name, topic.msgtype, msg, stamp


def pod_stow_from_message(msg: Any) -> PodStowRecord:
    """Inverse of pod_stow_to_message; BagFormatError naming the topic and field."""
    name = TOPICS['pod_stow'].name
    bins = [PodBin(b.bin_id, image_from_msg(b.pre_image, f'{name} bins[{i}].pre_image'),
                   image_from_msg(b.pre_masks, f'{name} bins[{i}].pre_masks'),
                   float(b.bin_width_m), float(b.bin_height_m))
            for i, b in enumerate(msg.bins)]
    return PodStowRecord(
        stow_id=msg.stow_id, pod_id=msg.pod_id, stamp_ns=stamp_of(msg),
        induct_rgb=image_from_msg(msg.induct_image, f'{name} induct_image'),
        props=ItemProps(**{n: bool(getattr(msg.item, n)) for n in PROPERTY_NAMES}), bins=bins)
