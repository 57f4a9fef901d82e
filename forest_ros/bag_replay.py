# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""bag_replay: publishes an ARMBench-as-bag file onto the /stow topics (and the pod stows of
a bag that has them onto /pod/stow) at a chosen rate.

Messages go out in log-time order as the recorded CDR bytes (no re-serialization), with the
log-time axis scaled so that stow events (and pod stows) start at ``rate`` per second; the
post-stow topics of an event follow its pre-stow topics after the proportionally scaled stow
duration. Only the schema topics the bag holds get a publisher.
"""

from __future__ import annotations

import importlib
import sys
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from forest_model.bag import bag_info, iter_raw
from forest_model.bag.schema import MEASUREMENT_TOPICS, POST_PHASE_TOPICS, TOPICS
from forest_model.errors import ForestError
from forest_ros.lifecycle import run_node
from forest_ros.params import declare_parameters

_CONTEXT = TOPICS['context'].name
#: the topics whose messages start an event (stow events, pod stows).
_STARTS = (_CONTEXT, TOPICS['pod_stow'].name)


def wanted_subscribers(topics, need: int) -> dict[str, int]:
    """Subscribers each replayed topic waits for: the pre-stow topics ``need`` (foresight
    node, planner, ...; the induct station's optional ones too: both nodes subscribe to them
    whether or not the cell has them), the post-stow topics one (the foresight node scores
    itself on them), the measurement topics none (no node reads them)."""
    return {name: (min(need, 1) if name in POST_PHASE_TOPICS else need)
            for name in topics if name not in MEASUREMENT_TOPICS}


def message_class(msgtype: str):
    """'pkg/msg/Name' -> the rclpy message class."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class BagReplay(Node):
    """Replays one bag; :meth:`run` returns the number of events published."""

    def __init__(self, **kwargs):
        super().__init__('bag_replay', **kwargs)
        declare_parameters(self, 'replay')
        self.bag = self.get_parameter('bag').value
        if not self.bag:
            raise ForestError('parameter bag: required (e.g. --ros-args -p bag:=bags/sample_test)')
        self.info = bag_info(self.bag)
        self.qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {}
        for topic in TOPICS.values():
            if topic.name not in self.info.topics or (
                    not self.get_parameter('include_post').value
                    and topic.name in POST_PHASE_TOPICS):
                continue
            self.pubs[topic.name] = self.create_publisher(message_class(topic.msgtype),
                                                          topic.name.lstrip('/'), self.qos)

    def wait_for_subscribers(self) -> bool:
        need = self.get_parameter('wait_for_subscribers').value
        deadline = time.monotonic() + self.get_parameter('wait_timeout_s').value
        wanted = {self.pubs[name]: n for name, n in wanted_subscribers(self.pubs, need).items()}
        while need and time.monotonic() < deadline:
            if all(p.get_subscription_count() >= n for p, n in wanted.items()):
                return True
            time.sleep(0.05)
        return not need

    def run(self) -> int:
        log = self.get_logger()
        n_events = self.info.events + self.info.pod_stows
        max_events = self.get_parameter('max_events').value or n_events
        rate = float(self.get_parameter('rate').value)
        duration_s = (self.info.end_ns - self.info.start_ns) / 1e9
        natural = n_events / duration_s if n_events > 1 and duration_s > 0 else rate
        speed = rate / natural     # log seconds per wall second
        log.info(f'replaying {self.bag}: {n_events} events at {rate:g}/s '
                 f'(x{speed:.1f} of recorded time)')
        if not self.wait_for_subscribers():
            log.warning('not every stow topic has a subscriber; replaying anyway')
        start_wall, start_log, sent = time.monotonic(), None, 0
        every = max(1, min(max_events, n_events) // 10)
        for topic, _msgtype, data, log_time in iter_raw(self.bag):
            if not self.context.ok():     # SIGINT/SIGTERM: stop publishing, exit cleanly
                break
            pub = self.pubs.get(topic)
            if pub is None:
                continue
            if topic in _STARTS:
                if sent >= max_events:
                    break
                sent += 1
                if sent % every == 0 or sent == min(max_events, n_events):
                    log.info(f'event {sent}/{min(max_events, n_events)}')
            if start_log is None:
                start_log = log_time
            due = start_wall + (log_time - start_log) / 1e9 / speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            try:
                pub.publish(data)
            except Exception:  # noqa: BLE001 - publishing fails once shutdown began
                if self.context.ok():
                    raise
                break
        time.sleep(0.5)   # let reliable writers deliver the last samples
        log.info(f'done: {sent} events from {self.bag}')
        return sent


def main(argv=None) -> int:
    return run_node('bag_replay', BagReplay, argv, threads=1, spin=False)


if __name__ == '__main__':
    sys.exit(main())
