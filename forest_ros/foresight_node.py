# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node: predicts post-stow bin states, serves PredictStow, scores itself online."""

from __future__ import annotations

from collections import OrderedDict, deque
import math
import os
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from forest_interfaces.msg import (
    DloEstimate,
    ForesightResult,
    ForesightScore,
    StowContext,
    StowOutcome,
)
from forest_interfaces.srv import PredictStow
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image

from forest_model.bag import BagWriter
from forest_model.bag.schema import TOPICS
from forest_model.errors import ForestError, InvalidInputError
from forest_model.foresight import ForesightEngine, StowQuery
from forest_model.sync import EventSynchronizer, LatencyStats
from forest_ros import convert
from forest_ros.lifecycle import run_node
from forest_ros.params import declare_parameters, model_paths, validate_parameter

PRE_PARTS = ('context', 'pre_image', 'pre_masks', 'induct_image')
POST_PARTS = ('post_image', 'post_masks')
_MSG_CLASSES = {'forest_interfaces/msg/StowContext': StowContext,
                'forest_interfaces/msg/StowOutcome': StowOutcome,
                'sensor_msgs/msg/Image': Image}
_RGB = ('rgb8', 'bgr8')
_LABELS = ('mono16', 'mono8')


class ForesightNode(Node):
    """Subscribes to the /stow topics, predicts, publishes, serves PredictStow, records."""

    def __init__(self, **kwargs):
        super().__init__('foresight_node', **kwargs)
        declare_parameters(self, 'foresight')
        p = self._param
        model_path, dlo_path = model_paths(self)
        self.engine = ForesightEngine.load(model_path, dlo_path=dlo_path, device=p('device'),
                                           threads=p('torch_threads'))
        self.get_logger().info(f'loaded {self.engine.describe()}')

        self.io_group = ReentrantCallbackGroup()
        self.inference_group = MutuallyExclusiveCallbackGroup()
        self._lock = threading.Lock()
        self._jobs: deque = deque()
        self.pre_sync = EventSynchronizer(PRE_PARTS, timeout_s=p('sync_timeout_s'),
                                          max_pending=p('max_pending'))
        self.post_sync = EventSynchronizer(POST_PARTS, timeout_s=p('sync_timeout_s'),
                                           max_pending=p('max_pending'))
        self._queries: OrderedDict[int, StowQuery] = OrderedDict()   # stamp -> pre-stow query
        self._predictions: OrderedDict[int, tuple] = OrderedDict()   # stamp -> (query, result)
        self._outcomes: OrderedDict[int, StowOutcome] = OrderedDict()
        self._waiting_posts: OrderedDict[int, dict] = OrderedDict()
        self.latency = LatencyStats()
        self.counts = dict.fromkeys(('events', 'predictions', 'requests', 'scores',
                                     'errors', 'dropped'), 0)
        self._scores: deque[tuple[float, float]] = deque(maxlen=1000)

        self.writer = None
        if p('record_path'):
            self.writer = BagWriter(p('record_path'))
            self._writer_lock = threading.Lock()
            self.get_logger().info(f'recording to {p("record_path")}')

        reliable = QoSProfile(depth=p('queue_depth'), reliability=ReliabilityPolicy.RELIABLE)
        image_qos = qos_profile_sensor_data if p('image_qos') == 'sensor_data' else reliable
        for part in PRE_PARTS + POST_PARTS + ('outcome',):
            topic = TOPICS[part]
            qos = image_qos if topic.msgtype == 'sensor_msgs/msg/Image' else reliable
            self.create_subscription(
                _MSG_CLASSES[topic.msgtype], topic.name.lstrip('/'),
                lambda data, part=part: self.part_callback(part, data), qos,
                callback_group=self.io_group, raw=True)

        self.foresight_pub = self.create_publisher(ForesightResult, 'forest/foresight', reliable)
        self.dlo_pub = self.create_publisher(DloEstimate, 'forest/dlo', reliable)
        self.score_pub = self.create_publisher(ForesightScore, 'forest/score', reliable)
        self.overlay_pub = self.create_publisher(Image, 'forest/overlay', reliable)
        self.status_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(PredictStow, p('service_name'), self.predict_stow_callback,
                            callback_group=self.inference_group)
        self.create_timer(0.005, self.inference_callback, callback_group=self.inference_group)
        self.create_timer(0.5, self.expire_callback, callback_group=self.io_group)
        self.create_timer(p('status_period_s'), self.status_callback, callback_group=self.io_group)
        self.add_on_set_parameters_callback(self.parameters_callback)
        self.get_logger().info('ready')

    # -- parameters ------------------------------------------------------------------------
    def _param(self, name):
        return self.get_parameter(name).value

    def parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            error = validate_parameter('foresight', param.name, param.value)
            if error:
                return SetParametersResult(successful=False, reason=error)
        return SetParametersResult(successful=True)

    # -- topic input -----------------------------------------------------------------------
    def part_callback(self, part: str, data: bytes) -> None:
        """Record the raw message, decode and validate it, and file it under its stamp."""
        topic = TOPICS[part]
        self._record(topic.name, topic.msgtype, data, time.time_ns())
        try:
            msg = deserialize_message(data, _MSG_CLASSES[topic.msgtype])
            key = convert.stamp_to_ns(msg.header.stamp)
            if part == 'outcome':
                self._remember(self._outcomes, key, msg)
                return
            value = self._decode(part, msg)
        except (InvalidInputError, ValueError) as exc:
            self._error(f'{topic.name}: {exc}')
            return
        now = time.monotonic()
        sync = self.pre_sync if part in PRE_PARTS else self.post_sync
        complete, dropped = sync.add(key, part, value, now)
        self._report_dropped(dropped)
        if complete is None:
            return
        with self._lock:
            self._jobs.append(('predict' if part in PRE_PARTS else 'score', key, complete))

    def _decode(self, part, msg):
        if part == 'context':
            if not msg.stow_id:
                raise InvalidInputError('stow_id: empty')
            convert.intent_from_msg(msg.intent)   # validates the boxes now
            return msg
        encodings = _RGB if part.endswith('image') else _LABELS
        return convert.image_to_array(msg, field=part, encodings=encodings)

    def expire_callback(self) -> None:
        now = time.monotonic()
        self._report_dropped(self.pre_sync.expire(now) + self.post_sync.expire(now))

    def _report_dropped(self, dropped) -> None:
        for d in dropped:
            self.counts['dropped'] += 1
            self.get_logger().warning(
                f'dropped incomplete stow at stamp {d.key}: {d.reason}; '
                f'have {list(d.present)}, missing {list(d.missing)}')

    # -- inference -------------------------------------------------------------------------
    def inference_callback(self) -> None:
        with self._lock:
            if not self._jobs:
                return
            kind, key, parts = self._jobs.popleft()
        try:
            if kind == 'predict':
                self._predict_event(key, parts)
            else:
                self._score_event(key, parts)
        except ForestError as exc:
            self._failed(kind, key, parts, str(exc))
        except Exception as exc:  # noqa: BLE001 - the node keeps serving whatever happens
            self._failed(kind, key, parts, f'unexpected {type(exc).__name__}: {exc}')

    def _failed(self, kind: str, key: int, parts: dict, reason: str) -> None:
        """Warn, and tell subscribers that this stow got no prediction (and why)."""
        self._error(f'stamp {key}: {reason}')
        if kind == 'predict':
            context = parts['context']
            msg = ForesightResult(header=context.header, stow_id=context.stow_id,
                                  success=False, message=reason, model=self.engine.name)
            self.foresight_pub.publish(msg)
            self._record_msg('/forest/foresight', 'forest_interfaces/msg/ForesightResult', msg)

    def _predict_event(self, key: int, parts: dict) -> None:
        context: StowContext = parts['context']
        self.counts['events'] += 1
        query = StowQuery(
            stow_id=context.stow_id, pre_rgb=parts['pre_image'], pre_labels=parts['pre_masks'],
            induct_rgb=parts['induct_image'], props=convert.props_from_msg(context.item),
            bin_width_m=float(context.bin_width_m), bin_height_m=float(context.bin_height_m))
        intent = convert.intent_from_msg(context.intent)
        result = self.engine.predict(query, [intent], steps=self._param('steps'),
                                     samples=self._param('samples'),
                                     seed=self._param('seed'))[0]
        self.latency.add(result.latency_ms)
        self.counts['predictions'] += 1
        header = context.header
        msg = self._result_msg(header, context.stow_id, result)
        self.foresight_pub.publish(msg)
        self._record_msg('/forest/foresight', 'forest_interfaces/msg/ForesightResult', msg)
        dlo = DloEstimate(header=header, stow_id=context.stow_id, dlo_m=result.dlo_m,
                          dlo_geometric_m=result.dlo_geometric_m)
        self.dlo_pub.publish(dlo)
        self._record_msg('/forest/dlo', 'forest_interfaces/msg/DloEstimate', dlo)
        overlay = self.engine.overlay(query, result)
        self.overlay_pub.publish(convert.array_to_image(overlay, 'rgb8', header))
        overlay_dir = self._param('overlay_dir')
        if overlay_dir:
            self.engine.save_overlay(os.path.join(overlay_dir, f'{context.stow_id}.png'),
                                     overlay)
        self._remember(self._predictions, key, (query, intent, result, context))
        self._flush()
        waiting = self._waiting_posts.pop(key, None)
        if waiting is not None:
            self._score_event(key, waiting)

    def _score_event(self, key: int, parts: dict) -> None:
        entry = self._predictions.get(key)
        if entry is None:
            if self.pre_sync_has(key):
                self._remember(self._waiting_posts, key, parts)   # its prediction is coming
                return
            raise InvalidInputError(
                f'post-stow images without a pre-stow prediction (unknown stow at stamp {key})')
        query, intent, result, context = entry
        score = ForesightScore(header=context.header, stow_id=context.stow_id)
        try:
            s = self.engine.score(query, intent, result, parts['post_image'],
                                  parts['post_masks'])
        except ForestError as exc:
            score.success, score.message = False, str(exc)
            self.get_logger().warning(f'{context.stow_id}: not scored: {exc}')
        else:
            score.success = True
            score.n_iou, score.o_iou, score.baseline_n_iou = s.n_iou, s.o_iou, s.baseline_n_iou
            outcome = self._outcomes.get(key)
            score.dlo_error_m = (result.dlo_m - (outcome.lo_after_m - outcome.lo_before_m)
                                 if outcome is not None else math.nan)
            self.counts['scores'] += 1
            self._scores.append((s.n_iou, s.baseline_n_iou))
        self.score_pub.publish(score)
        self._record_msg('/forest/score', 'forest_interfaces/msg/ForesightScore', score)
        self._flush()

    def pre_sync_has(self, key: int) -> bool:
        with self._lock:
            queued = any(k == key and kind == 'predict' for kind, k, _ in self._jobs)
        return queued or key in self.pre_sync

    def predict_stow_callback(self, request, response):
        """PredictStow: K candidate intents of one stow, answered as one batch."""
        start = time.perf_counter()
        self.counts['requests'] += 1
        try:
            k = len(request.candidates)
            max_k = self._param('max_candidates')
            if not 1 <= k <= max_k:
                raise InvalidInputError(f'candidates: K = {k}, expected 1 to {max_k}')
            intents = [convert.intent_from_msg(c, field=f'candidates[{i}]')
                       for i, c in enumerate(request.candidates)]
            item_mask = None
            if request.item_mask.height or request.item_mask.width or request.item_mask.data:
                item_mask = convert.image_to_array(request.item_mask, field='item_mask',
                                                   encodings=('mono8',)) > 0
            query = StowQuery(
                stow_id=request.stow_id,
                pre_rgb=convert.image_to_array(request.pre_image, field='pre_image',
                                               encodings=_RGB),
                pre_labels=convert.image_to_array(request.pre_masks, field='pre_masks',
                                                  encodings=_LABELS),
                induct_rgb=convert.image_to_array(request.induct_image, field='induct_image',
                                                  encodings=_RGB) if item_mask is None else None,
                item_mask=item_mask, props=convert.props_from_msg(request.item),
                bin_width_m=float(request.bin_width_m) or self._param('default_bin_width_m'),
                bin_height_m=float(request.bin_height_m) or self._param('default_bin_height_m'))
            steps = int(request.steps) or self._param('steps')
            samples = int(request.samples) or self._param('samples')
            seed = int(request.seed) if request.seed >= 0 else self._param('seed')
            for name, value in (('steps', steps), ('samples', samples)):
                error = validate_parameter('foresight', name, value)
                if error:
                    raise InvalidInputError(error)
            results = self.engine.predict(query, intents, steps=steps, samples=samples,
                                          seed=seed)
        except ForestError as exc:
            self._error(f'PredictStow {request.stow_id!r}: {exc}')
            response.success, response.message = False, str(exc)
            response.latency_ms = (time.perf_counter() - start) * 1e3
            return response
        except Exception as exc:  # noqa: BLE001 - the node keeps serving whatever happens
            self._error(f'PredictStow {request.stow_id!r}: {type(exc).__name__}: {exc}')
            response.success = False
            response.message = f'internal error: {type(exc).__name__}: {exc}'
            return response
        response.results = [self._result_msg(request.header, request.stow_id, r)
                            for r in results]
        response.success, response.message = True, f'{len(results)} predictions'
        response.latency_ms = (time.perf_counter() - start) * 1e3
        self.latency.add(response.latency_ms)
        return response

    def _result_msg(self, header, stow_id: str, result) -> ForesightResult:
        msg = ForesightResult(header=header, stow_id=stow_id, success=True)
        msg.intent = convert.intent_to_msg(result.intent)
        msg.slot_masks = [convert.array_to_image(m.astype('uint8') * 255, 'mono8', header)
                          for m in result.slot_masks]
        msg.label_image = convert.array_to_image(result.label_image, 'mono16', header)
        msg.new_item_probability = convert.array_to_image(result.new_item_probability, '32FC1',
                                                          header)
        msg.dlo_m, msg.dlo_geometric_m = float(result.dlo_m), float(result.dlo_geometric_m)
        msg.confidence, msg.latency_ms = float(result.confidence), float(result.latency_ms)
        msg.steps, msg.samples, msg.model = result.steps, result.samples, self.engine.name
        return msg

    # -- status, errors, recording ------------------------------------------------------------
    def status_callback(self) -> None:
        pct = self.latency.percentiles()
        n_iou = [s[0] for s in self._scores]
        base = [s[1] for s in self._scores]
        status = DiagnosticStatus(name='forest_ros: foresight_node',
                                  hardware_id=self.engine.device)
        status.level = (DiagnosticStatus.OK if self.counts['errors'] == 0
                        else DiagnosticStatus.WARN)
        status.message = 'serving'
        values = {'model': self.engine.name, 'device': self.engine.device,
                  'latency_p50_ms': f'{pct[50]:.1f}', 'latency_p90_ms': f'{pct[90]:.1f}',
                  'latency_p99_ms': f'{pct[99]:.1f}',
                  'mean_n_iou': f'{sum(n_iou) / len(n_iou):.4f}' if n_iou else 'nan',
                  'mean_baseline_n_iou': f'{sum(base) / len(base):.4f}' if base else 'nan',
                  'pending_sets': str(len(self.pre_sync) + len(self.post_sync)),
                  **{k: str(v) for k, v in self.counts.items()}}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(array)

    def _error(self, text: str) -> None:
        self.counts['errors'] += 1
        self.get_logger().warning(text)

    def _remember(self, store: OrderedDict, key, value) -> None:
        with self._lock:
            store[key] = value
            while len(store) > self._param('max_pending') * 4:
                store.popitem(last=False)

    def _record(self, topic: str, msgtype: str, data: bytes, time_ns: int) -> None:
        if self.writer is not None:
            with self._writer_lock:
                if self.writer is not None:   # closed meanwhile by shutdown
                    self.writer.write_raw(topic, msgtype, data, time_ns)

    def _record_msg(self, topic: str, msgtype: str, msg) -> None:
        if self.writer is not None:
            self._record(topic, msgtype, serialize_message(msg), time.time_ns())

    def _flush(self) -> None:
        if self.writer is not None:
            with self._writer_lock:
                if self.writer is not None:
                    self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            with self._writer_lock:
                self.writer.close()
                self.writer = None


def main(argv=None) -> int:
    return run_node('foresight_node', ForesightNode, argv, threads=4)


if __name__ == '__main__':
    sys.exit(main())
