# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A test-process node that collects what the forest_ros nodes publish."""

from collections import defaultdict
import time

from diagnostic_msgs.msg import DiagnosticArray
from forest_interfaces.msg import DloEstimate, ForesightResult, ForesightScore, PlannerChoice
from forest_interfaces.srv import PredictStow
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from forest_ros import service_call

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

    def predict_client(self, name: str = 'forest/predict_stow', timeout: float = 60.0):
        """A PredictStow client whose answers are known to reach it. Seeing the server is not
        enough: until the server has matched the client's response reader, answers are lost
        (see forest_ros.service_call). A K = 0 request, answered at once with an error,
        settles that before the caller's own requests."""
        client = self.node.create_client(PredictStow, name)
        assert client.wait_for_service(timeout_sec=timeout), f'{name} never appeared'
        answer = service_call.call(self.executor, client, PredictStow.Request(stow_id='hello'),
                                   timeout_s=timeout, resend_after_s=2.0)
        assert answer is not None and 'K = 0' in answer.message, answer
        return client

    def call(self, client, request, timeout: float = 120.0):
        """The answer to one request (resent when lost); fails the test when none comes."""
        answer = service_call.call(self.executor, client, request, timeout_s=timeout)
        assert answer is not None, f'no answer from {client.srv_name} within {timeout:g} s'
        return answer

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
