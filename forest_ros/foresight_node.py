# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node: predicts post-stow bin states, serves PredictStow and PredictPod
(pod_service), scores itself online. Subscriptions and timers (reentrant group) only decode,
validate and file parts (online.tracker); complete topic stows go to a bounded backlog served
by one inference worker. Each service has its own callback group and takes the model before
queued topic work (PriorityGate). What is answered and within which limits: online.policy.
"""

from __future__ import annotations

import sys
import threading
import time

from forest_interfaces.msg import StowContext, StowOutcome
from forest_interfaces.srv import PredictStow
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image

from forest_model.bag.schema import TOPICS
from forest_model.errors import ConfigError, ForestError, InvalidInputError
from forest_model.online.engine import ForesightEngine, overlay_path
from forest_model.online.policy import ServingPolicy
from forest_model.online.sync import Backlog, Counts, LatencyStats, PriorityGate
from forest_model.online.tracker import POST_PARTS, PRE_PARTS, Action, StowTracker
from forest_model.online.tracker import stow_of as _of
from forest_ros import convert
from forest_ros.foresight_outputs import ForesightOutputs
from forest_ros.lifecycle import run_node
from forest_ros.params import (
    declare_parameters,
    model_paths,
    node_sampling,
    policy_settings,
    validate_parameter,
)
from forest_ros.pod_service import PodService

_MSG_CLASSES = {'forest_interfaces/msg/StowContext': StowContext,
                'forest_interfaces/msg/StowOutcome': StowOutcome,
                'sensor_msgs/msg/Image': Image}
_COUNTS = ('events', 'predictions', 'requests', 'scores', 'errors', 'dropped', 'decode_errors',
           'rejected', 'notices', 'outcomes', 'backlog_dropped')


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
                                           precision=p('precision'))
        self.get_logger().info(f'loaded {self.engine.describe()}')
        self.policy = ServingPolicy(self.engine)
        self.policy.configure(**policy_settings(p), log=self.get_logger().info)
        self.tracker = StowTracker(timeout_s=p('sync_timeout_s'), max_pending=p('max_pending'),
                                   stow_id_of=lambda part: part[0].stow_id)
        self.backlog, self.gate = Backlog(p('max_backlog')), PriorityGate()
        self.latency, self.counts = LatencyStats(), Counts(_COUNTS)
        reliable = QoSProfile(depth=p('queue_depth'), reliability=ReliabilityPolicy.RELIABLE)
        image_qos = qos_profile_sensor_data if p('image_qos') == 'sensor_data' else reliable
        self.out = ForesightOutputs(self, reliable, p('record_path'), self.engine.name)
        io = ReentrantCallbackGroup()
        for part in PRE_PARTS + POST_PARTS + ('outcome',):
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
        try:
            msg = convert.decode_message(data, _MSG_CLASSES[topic.msgtype], topic=topic.name)
        except InvalidInputError as exc:
            return self._error(str(exc), 'decode_errors', 'rejected')
        key = convert.stamp_to_ns(msg.header.stamp)
        try:
            value = convert.decode_part(part, msg,
                                        max_pixels=self.policy.limits.max_image_pixels)
        except (ForestError, ValueError) as exc:
            stow_id = getattr(msg, 'stow_id', '') or self.tracker.stow_id_at(key)
            return self._error(f'{topic.name} at stamp {key}{_of(stow_id)}: {exc}', 'rejected')
        if part == 'outcome':
            self.counts.add('outcomes')
            self.out.recorder.raw(topic.name, topic.msgtype, data, received)
            return self._act(self.tracker.add_outcome(key, msg.stow_id, msg, time.monotonic()))
        add = self.tracker.add_pre if part in PRE_PARTS else self.tracker.add_post
        self._act(add(key, part, (value, data, received), time.monotonic()))

    def _act(self, action: Action) -> None:
        """Carry out what the tracker said about a filed part (see StowTracker)."""
        if action.kind in ('predict', 'score'):
            job = (action.kind, action.key, action.parts, action.prediction)
            for kind, key, parts, _ in self.backlog.put(job):
                self.counts.add('backlog_dropped')
                stow_id = parts['context'][0].stow_id if 'context' in parts else (
                    self.tracker.stow_id_at(key))
                self._failed(kind, key, parts, f'backlog full (max_backlog = '
                             f'{self.backlog.max_len}): dropped the oldest queued {kind} of '
                             f'stamp {key}{_of(stow_id)}')
        elif action.kind in ('conflict', 'reject'):
            self._error(action.message, 'rejected')
            for stow_id in action.stow_ids:   # no prediction for them; say why
                self.out.failure(action.key, stow_id, action.message)
        elif action.kind == 'unscored':
            self._unscored(action)
        elif action.kind in ('notice', 'held'):
            self._error(action.message, 'notices')

    def _unscored(self, action: Action) -> None:
        self._error(action.message, 'rejected')
        self.out.unscored(action)

    def expire_callback(self) -> None:
        for action in self.tracker.release(now := time.monotonic()):   # outcome never came
            self._act(action)
        for d in self.tracker.expire(now):
            self.counts.add('dropped')
            what = ('the post phase' if d.missing == PRE_PARTS else   # its pre phase never came
                    f'incomplete stow{_of(self.tracker.stow_id_at(d.key))}')
            self.get_logger().warning(f'dropped {what} at stamp {d.key}: {d.reason}; have '
                                      f'{list(d.present)}, missing {list(d.missing)}')

    # -- inference (one worker thread) ---------------------------------------------------------
    def _work_loop(self) -> None:
        while (job := self.backlog.get()) is not None:
            with self.gate.hold(urgent=False):
                try:
                    self._run_job(*job)
                except Exception as exc:  # noqa: BLE001 - e.g. publishing during shutdown
                    self.get_logger().error(f'inference worker: {type(exc).__name__}: {exc}')

    def _run_job(self, kind: str, key: int, parts: dict, prediction) -> None:
        try:
            if kind == 'predict':
                self._predict_event(key, parts)
            else:
                self._score_event(key, parts, prediction)
        except ForestError as exc:
            self._failed(kind, key, parts, str(exc))
        except Exception as exc:  # noqa: BLE001 - the node keeps serving whatever happens
            self._failed(kind, key, parts, f'unexpected {type(exc).__name__}: {exc}')

    def _failed(self, kind: str, key: int, parts: dict, reason: str) -> None:
        """Warn, and tell subscribers that this stow got no prediction (and why)."""
        if kind != 'predict':
            self._error(f'stamp {key}{_of(self.tracker.stow_id_at(key))}: not scored: {reason}')
            return
        held, context = self.tracker.failed(key), parts['context'][0]
        self._error(f'stamp {key}{_of(context.stow_id)}: {reason}')
        self.out.failure(key, context.stow_id, reason, context.header, record=True)
        if held is not None:
            self._unscored(held)

    def _predict_event(self, key: int, parts: dict) -> None:
        context: StowContext = parts['context'][0]
        if not self.tracker.wanted(key):
            return   # withdrawn (duplicate stamp): the failure was published with the warning
        self.counts.add('events')
        own = node_sampling(self._param, self.engine.model.sampling)
        self.policy.check_work(1, own.samples, own.steps)
        query, intent = convert.query_from_parts(parts), convert.intent_from_msg(context.intent)
        answer = self.policy.answer(query, [intent], self.policy.sampling(
            steps=own.steps, samples=own.samples, seed=own.seed), always_forest=True)[0]
        after = self.tracker.predicted(key, (query, intent, answer.forest, context),
                                       time.monotonic())
        if after.kind == 'withdrawn':
            self._error(f'stamp {key}{_of(context.stow_id)}: prediction withdrawn before it was '
                        'published (duplicate stamp)')
            return
        self.latency.add(answer.result.latency_ms)
        self.counts.add('predictions')
        self.out.recorder.parts(parts)   # recorded once the model accepted them: they read back
        overlay = self.engine.overlay(query, answer.result)
        self.out.answer(context.header, context.stow_id, answer, overlay)
        if self._param('overlay_dir'):
            self.engine.save_overlay(overlay_path(self._param('overlay_dir'), key,
                                                  context.stow_id), overlay)
        if after.kind == 'score':   # its post phase came first
            self._run_job('score', key, after.parts, after.prediction)
        elif after.kind == 'unscored':
            self._unscored(after)

    def _score_event(self, key: int, parts: dict, prediction) -> None:
        query, intent, result, context = prediction
        self.out.recorder.parts(parts)
        outcome = self.tracker.outcome(key)
        got = self.policy.self_score(query, intent, result, parts['post_image'][0],
                                     parts['post_masks'][0], None if outcome is None else
                                     outcome.lo_after_m - outcome.lo_before_m)
        if got.error is not None:
            self.get_logger().warning(f'stamp {key}{_of(context.stow_id)}: not scored: '
                                      f'{got.error}')
        else:
            self.counts.add('scores')
        if got.change:
            self.get_logger().info(got.change)
        self.out.self_score(context.header, context.stow_id, got.score, got.dlo_error_m,
                            got.error)

    # -- PredictStow -----------------------------------------------------------------------
    def predict_stow_callback(self, request, response):
        """PredictStow: K candidate intents of one stow, answered as one batch."""
        start = time.perf_counter()
        self.counts.add('requests')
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
            self._error(f'PredictStow {request.stow_id!r}: {text}')
            response.success = False
            response.message = f'internal error: {text}' if internal else text
        else:
            response.results = [convert.result_msg(request.header, request.stow_id, a.result,
                                                   self.engine.name, a.fallback) for a in answers]
            response.success, response.message = True, f'{len(answers)} predictions'
            self.latency.add((time.perf_counter() - start) * 1e3)
        response.latency_ms = (time.perf_counter() - start) * 1e3
        return response

    # -- status, errors ------------------------------------------------------------------------
    def status_callback(self) -> None:
        pct, tracked = self.latency.percentiles(), self.tracker.counts()
        values = {'model': self.engine.name, 'device': self.engine.device,
                  'precision': self.engine.model.precision.describe(),
                  **{f'latency_p{q}_ms': f'{pct[q]:.1f}' for q in (50, 90, 99)},
                  'backlog': str(len(self.backlog)),
                  'requests_waiting': str(self.gate.urgent_waiting),
                  **{k: str(tracked[k]) for k in ('pending_sets', 'held_posts',
                                                  'conflicted_stamps', 'awaiting_outcome')},
                  **self.policy.status(),
                  **{k: str(v) for k, v in self.counts.snapshot().items()}}
        self.out.diagnostics(self, values, self.engine.device, self.counts['errors'] == 0)

    def _error(self, text: str, *counts: str) -> None:
        self.counts.add('errors', *counts)
        self.get_logger().warning(text)

    def close(self) -> None:
        self.backlog.close()
        self._worker.join(timeout=60)
        self.out.close()


def main(argv=None) -> int:
    return run_node('foresight_node', ForesightNode, argv, threads=4)


if __name__ == '__main__':
    sys.exit(main())
