# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Publishing stows (and anything else) onto the /stow topics from a test process."""

import os
import re

from forest_interfaces.msg import ItemDimensions, StowContext, StowOutcome
from forest_interfaces.srv import PredictStow
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from forest_model.launch import NodeProcess, local_ros_env
from forest_ros import convert

TOPIC_TYPES = {
    'context': ('stow/context', StowContext),
    'pre_image': ('stow/pre/image', Image),
    'pre_masks': ('stow/pre/masks', Image),
    'induct_image': ('stow/induct/image', Image),
    'post_image': ('stow/post/image', Image),
    'post_masks': ('stow/post/masks', Image),
    'outcome': ('stow/outcome', StowOutcome),
}
PRE = ('context', 'pre_image', 'pre_masks', 'induct_image')
POST = ('outcome', 'post_image', 'post_masks')
#: the induct station's optional parts (a node waits for them where induct_side_camera /
#: item_dimensions say the cell has them).
STATION_TYPES = {
    'induct_side_image': ('stow/induct/side_image', Image),
    'dimensions': ('stow/induct/dimensions', ItemDimensions),
}
STATION = tuple(STATION_TYPES)


def header(stamp_ns: int, frame: str = 'bin_camera') -> Header:
    return Header(stamp=convert.ns_to_stamp(stamp_ns), frame_id=frame)


def stow_messages(event, stamp_ns: int, stow_id: str) -> dict:
    """part -> message of one stow built from a StowEvent, at stamp_ns under stow_id; the
    side image is the event's, else its induct image (the pymunk world's side view is its
    induct view), the dimensions the event's (zeros: not known)."""
    hdr = header(stamp_ns)
    side = event.induct_rgb if event.induct_side_rgb is None else event.induct_side_rgb
    return {
        'induct_side_image': convert.array_to_image(side, 'rgb8', header(stamp_ns,
                                                                         'induct_side_camera')),
        'dimensions': convert.dimensions_to_msg(event.dimensions, header(stamp_ns,
                                                                         'induct_camera'),
                                                stow_id),
        'context': StowContext(header=hdr, stow_id=stow_id, bin_id=event.bin_id,
                               intent=convert.intent_to_msg(event.intent),
                               item=convert.props_to_msg(event.props),
                               bin_width_m=event.bin_width_m, bin_height_m=event.bin_height_m),
        'pre_image': convert.array_to_image(event.pre_rgb, 'rgb8', hdr),
        'pre_masks': convert.array_to_image(event.pre_labels, 'mono16', hdr),
        'induct_image': convert.array_to_image(event.induct_rgb, 'rgb8', header(stamp_ns,
                                                                                'induct_camera')),
        'outcome': StowOutcome(header=hdr, stow_id=stow_id, bin_id=event.bin_id,
                               success=bool(event.success), lo_before_m=event.lo_before_m,
                               lo_after_m=event.lo_after_m),
        'post_image': convert.array_to_image(event.post_rgb, 'rgb8', hdr),
        'post_masks': convert.array_to_image(event.post_labels, 'mono16', hdr),
    }


def predict_request(event, stow_id: str, intents, *, steps: int = 1,
                    samples: int = 1) -> PredictStow.Request:
    """A PredictStow request for the pre-stow state of a StowEvent and candidate intents (with
    the event's side image and catalogue dimensions where it has them)."""
    request = PredictStow.Request(stow_id=stow_id, steps=steps, samples=samples, seed=0)
    request.pre_image = convert.array_to_image(event.pre_rgb, 'rgb8')
    request.pre_masks = convert.array_to_image(event.pre_labels, 'mono16')
    request.induct_image = convert.array_to_image(event.induct_rgb, 'rgb8')
    request.item = convert.props_to_msg(event.props)
    request.bin_width_m, request.bin_height_m = event.bin_width_m, event.bin_height_m
    if event.induct_side_rgb is not None:
        request.induct_side_image = convert.array_to_image(event.induct_side_rgb, 'rgb8')
    request.dimensions = convert.dimensions_to_msg(event.dimensions)
    request.candidates = [convert.intent_to_msg(intent) for intent in intents]
    return request


class StowSender:
    """Publishers on every /stow input topic of a test node (reliable, deep queues)."""

    def __init__(self, collector, depth: int = 1000):
        self.collector = collector
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {part: collector.node.create_publisher(cls, topic, qos)
                     for part, (topic, cls) in {**TOPIC_TYPES, **STATION_TYPES}.items()}

    def wait_matched(self, subscribers: int = 1, timeout: float = 30.0, parts=PRE + POST) -> bool:
        return self.collector.spin_until(
            lambda: all(self.pubs[p].get_subscription_count() >= subscribers for p in parts),
            timeout)

    def publish(self, part: str, msg) -> None:
        """Publish a message, or raw bytes (serialized or not), on a part's topic."""
        self.pubs[part].publish(msg)

    def send(self, event, stamp_ns: int, stow_id: str, parts=PRE + POST) -> None:
        msgs = stow_messages(event, stamp_ns, stow_id)
        for part in parts:
            self.publish(part, msgs[part])


def serialized(msg) -> bytes:
    return serialize_message(msg)


def start_foresight(tmp_path, checkpoint, name='foresight', **params) -> NodeProcess:
    """foresight_node at its fastest settings (1 step, 1 sample) unless params say otherwise."""
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    defaults = {'model_path': str(checkpoint), 'steps': 1, 'samples': 1,
                'status_period_s': 0.5}
    return NodeProcess('foresight_node', {**defaults, **params}, env=env,
                       log_path=tmp_path / f'{name}.log')


def warnings(node: NodeProcess, pattern: str) -> list[str]:
    """The node's [WARN] lines matching a regular expression."""
    rx = re.compile(pattern)
    return [line for line in node.output().splitlines() if '[WARN]' in line and rx.search(line)]
