# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node: predicts post-stow bin states, serves PredictStow and PredictPod
(pod_service), scores itself online. Subscriptions and timers (reentrant group) only decode
and validate parts and hand them to online.serving.TopicServing, which files them
(online.tracker), queues complete topic stows for one inference worker (a bounded backlog)
and says what to publish; foresight_outputs turns that into messages. Each service has its
own callback group and takes the model before queued topic work (PriorityGate). What is
answered and within which limits: online.policy.
"""

from __future__ import annotations

import sys
import threading
import time

from forest_interfaces.msg import ItemDimensions, StowContext, StowOutcome
from forest_interfaces.srv import PredictStow
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image

from forest_model.bag.schema import TOPICS
from forest_model.errors import ConfigError, ForestError, InvalidInputError
from forest_model.online.engine import ForesightEngine
from forest_model.online.policy import ServingPolicy, item_fallback
from forest_model.online.serving import Filed, TopicServing
from forest_model.online.sync import PriorityGate
from forest_model.online.tracker import OPTIONAL_PARTS, POST_PARTS, PRE_PARTS
from forest_ros import convert
from forest_ros.foresight_outputs import ForesightOutputs
from forest_ros.lifecycle import run_node
from forest_ros.params import (
    declare_parameters,
    model_paths,
    node_sampling,
    policy_settings,
    station_parts,
    validate_parameter,
)
from forest_ros.pod_service import PodService

_MSG_CLASSES = {'forest_interfaces/msg/StowContext': StowContext,
                'forest_interfaces/msg/StowOutcome': StowOutcome,
                'forest_interfaces/msg/ItemDimensions': ItemDimensions,
                'sensor_msgs/msg/Image': Image}


class ForesightNode(Node):
    """Subscribes to the /stow topics, predicts, publishes, serves PredictStow, records."""

    def __init__(self, **kwargs):
        super().__init__('foresight_node', **kwargs)
        declare_parameters(self, 'foresight')
        p = self._param = lambda name: self.get_parameter(name).value
        model_path, dlo_path = model_paths(self)
        self.engine = ForesightEngine.load(model_path, dlo_path=dlo_path, device=p('device'),
                                           threads=p('torch_threads'),
                                           induct_px_per_m=p('induct_px_per_m'),
                                           induct_threshold=p('induct_threshold'),
                                           item_views=p('item_views'),
                                           precision=p('precision'))
        self.get_logger().info(f'loaded {self.engine.describe()}')
        self.policy = ServingPolicy(self.engine)
        self.policy.configure(**policy_settings(p), log=self.get_logger().info)
        reliable = QoSProfile(depth=p('queue_depth'), reliability=ReliabilityPolicy.RELIABLE)
        image_qos = qos_profile_sensor_data if p('image_qos') == 'sensor_data' else reliable
        self.out = ForesightOutputs(self, reliable, p('record_path'), self.engine.name)
        self.serving = TopicServing(self.policy, self.out, query_of=_query_of,
                                    timeout_s=p('sync_timeout_s'), max_pending=p('max_pending'),
                                    max_backlog=p('max_backlog'), optional=station_parts(p))
        self.gate = PriorityGate()
        io = ReentrantCallbackGroup()
        for part in PRE_PARTS + OPTIONAL_PARTS + POST_PARTS + ('outcome',):
            topic = TOPICS[part]
            self.create_subscription(
                _MSG_CLASSES[topic.msgtype], topic.name.lstrip('/'),
                lambda data, part=part: self.part_callback(part, data),
                image_qos if topic.msgtype == 'sensor_msgs/msg/Image' else reliable,
                callback_group=io, raw=True)
        self.create_service(PredictStow, p('service_name'), self.predict_stow_callback,
                            callback_group=MutuallyExclusiveCallbackGroup())
        PodService(self).serve(p('pod_service_name'))
        self.create_timer(0.25, self.expire_callback, callback_group=io)
        self.create_timer(p('status_period_s'), self.status_callback, callback_group=io)
        self.add_on_set_parameters_callback(self.parameters_callback)
        self._worker = threading.Thread(target=self._work_loop, name='foresight-inference',
                                        daemon=True)
        self._worker.start()
        self.get_logger().info('ready')

    # -- parameters ------------------------------------------------------------------------
    def parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            error = validate_parameter('foresight', param.name, param.value)
            if error:
                return SetParametersResult(successful=False, reason=error)
        changed = {param.name: param.value for param in params}
        try:
            self.policy.configure(**policy_settings(lambda n: changed.get(n, self._param(n))),
                                  log=self.get_logger().info)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- topic input -----------------------------------------------------------------------
    def part_callback(self, part: str, data: bytes) -> None:
        """Decode and validate one message and file it under its stamp; never raises."""
        topic, received = TOPICS[part], time.time_ns()
        if not self.serving.takes(part):
            return
        try:
            msg = convert.decode_message(data, _MSG_CLASSES[topic.msgtype], topic=topic.name)
        except InvalidInputError as exc:
            return self.serving.undecodable(part, convert.raw_stamp_ns(data), str(exc))
        key = convert.stamp_to_ns(msg.header.stamp)
        try:
            value = convert.decode_part(part, msg,
                                        max_pixels=self.policy.limits.max_image_pixels)
        except (ForestError, ValueError) as exc:
            return self.serving.refuse(key, topic.name, getattr(msg, 'stow_id', ''), exc, part)
        if part == 'outcome':
            self.out.recorder.raw(topic.name, topic.msgtype, data, received)
            return self.serving.add_outcome(key, msg.stow_id, msg, time.monotonic())
        self.serving.add_part(key, part, Filed(value, data, received), time.monotonic())

    def expire_callback(self) -> None:
        self.serving.tick(time.monotonic())

    # -- inference (one worker thread) ---------------------------------------------------------
    def _work_loop(self) -> None:
        while (job := self.serving.next_job()) is not None:
            with self.gate.hold(urgent=False):
                try:
                    own = node_sampling(self._param, self.engine.model.sampling)
                    self.serving.run(job, sampling=own, overlay_dir=self._param('overlay_dir'))
                except Exception as exc:  # noqa: BLE001 - e.g. publishing during shutdown
                    self.get_logger().error(f'inference worker: {type(exc).__name__}: {exc}')

    # -- PredictStow -----------------------------------------------------------------------
    def predict_stow_callback(self, request, response):
        """PredictStow: K candidate intents of one stow, answered as one batch."""
        start = time.perf_counter()
        self.serving.counts.add('requests')
        try:
            sampling = self.policy.request(
                len(request.candidates), steps=request.steps, samples=request.samples,
                seed=request.seed, defaults=node_sampling(self._param, self.engine.model.sampling))
            intents = [convert.intent_from_msg(c, field=f'candidates[{i}]')
                       for i, c in enumerate(request.candidates)]
            query = convert.query_from_request(
                request, max_pixels=self.policy.limits.max_image_pixels,
                bin_width_m=self._param('default_bin_width_m'),
                bin_height_m=self._param('default_bin_height_m'))
            self.policy.check_response(len(intents), query.pre_labels)
            answers = self.policy.answer(query, intents, sampling,
                                         hold=self.gate.hold(urgent=True))
        except Exception as exc:  # noqa: BLE001 - the node keeps serving whatever happens
            internal = not isinstance(exc, ForestError)
            text = f'{type(exc).__name__}: {exc}' if internal else str(exc)
            self.serving.warn(f'PredictStow {request.stow_id!r}: {text}')
            response.success = False
            response.message = f'internal error: {text}' if internal else text
        else:
            response.results = [convert.result_msg(request.header, request.stow_id, a.result,
                                                   self.engine.name, a.fallback) for a in answers]
            note = item_fallback(answers[0].result)   # one item for every candidate
            response.success, response.message = True, '; '.join(
                [f'{len(answers)} predictions'] + ([note] if note else []))
            self.serving.latency.add((time.perf_counter() - start) * 1e3)
        response.latency_ms = (time.perf_counter() - start) * 1e3
        return response

    # -- status ------------------------------------------------------------------------------
    def status_callback(self) -> None:
        counts = self.serving.counts.snapshot()
        values = {'model': self.engine.name, 'device': self.engine.device,
                  'precision': self.engine.model.precision.describe(), **self.serving.status(),
                  'requests_waiting': str(self.gate.urgent_waiting), **self.policy.status(),
                  **{k: str(v) for k, v in counts.items()}}
        self.out.diagnostics(self, values, self.engine.device, counts['errors'] == 0)

    def close(self) -> None:
        self.serving.close()
        self._worker.join(timeout=60)
        self.out.close()


def _query_of(parts: dict):
    """The query and the intent of a complete pre phase (convert.decode_part's values)."""
    return convert.query_from_parts(parts), convert.intent_from_msg(parts['context'][0].intent)


def main(argv=None) -> int:
    return run_node('foresight_node', ForesightNode, argv, threads=4)


if __name__ == '__main__':
    sys.exit(main())
