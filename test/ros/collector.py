# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A test-process node that collects what the forest_ros nodes publish."""

from collections import defaultdict
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from forest_interfaces.msg import DloEstimate, ForesightResult, ForesightScore, PlannerChoice
from forest_interfaces.srv import PredictStow
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from forest_model.launch import NodeProcess, local_ros_env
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


def record_scored_stows(ros_context, world_checkpoint, bag, tmp_path, stows: int,
                        sig: int) -> tuple[int, str]:
    """foresight_node recording into tmp_path/recording while bag_replay plays ``stows``
    stows of ``bag``; once every score has arrived over DDS the node is stopped with
    ``sig``. Returns (its exit code, its output)."""
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    collector = Collector(ros_context, f'recording_test_{signal.Signals(sig).name.lower()}')
    node = NodeProcess('foresight_node', {'model_path': str(world_checkpoint), 'steps': 2,
                                          'record_path': str(tmp_path / 'recording')},
                       env=env, log_path=tmp_path / 'foresight.log')
    try:
        assert node.wait_for_log('ready', timeout=120), node.output()
        # forest/score is volatile: a score published before this subscription is matched is
        # lost to the test (the node still records it).
        assert collector.wait_for_publishers(('forest/score',), timeout=60), node.output()
        replay = NodeProcess('bag_replay', {'bag': str(bag), 'rate': 2.0,
                                            'max_events': stows}, env=env,
                             log_path=tmp_path / 'replay.log')
        assert collector.spin_until(lambda: len(collector.messages['forest/score']) >= stows,
                                    timeout=180), node.output()[-3000:]
        assert replay.wait(timeout=30) == 0
    finally:
        collector.close()
        rc = node.stop(sig)
    return rc, node.output()
