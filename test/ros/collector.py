# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A test-process node that collects what the forest_ros nodes publish."""

from collections import defaultdict
import time

from diagnostic_msgs.msg import DiagnosticArray
from forest_interfaces.msg import DloEstimate, ForesightResult, ForesightScore, PlannerChoice
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

OUTPUTS = {
    'forest/foresight': ForesightResult,
    'forest/score': ForesightScore,
    'forest/dlo': DloEstimate,
    'forest/overlay': Image,
    'planner/choice': PlannerChoice,
    '/diagnostics': DiagnosticArray,
}


class Collector:
    """Subscribes to every output topic and keeps the messages by topic."""

    def __init__(self, context, name='forest_test_collector'):
        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.messages = defaultdict(list)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.subscriptions = {
            topic: self.node.create_subscription(
                cls, topic, lambda msg, topic=topic: self.messages[topic].append(msg), qos)
            for topic, cls in OUTPUTS.items()}

    def wait_for_publishers(self, topics, timeout: float = 30.0) -> bool:
        """Spin until every topic's subscription is matched to a publisher. The outputs are
        volatile: what a node publishes before discovery has matched it to us is not ours."""
        return self.spin_until(
            lambda: all(self.subscriptions[t].get_publisher_count() >= 1 for t in topics),
            timeout)

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.1)
        return predicate()

    def status_value(self, key: str):
        """Latest value of a key in the foresight node's /diagnostics status."""
        for array in reversed(self.messages['/diagnostics']):
            for status in array.status:
                for kv in status.values:
                    if kv.key == key:
                        return kv.value
        return None

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
