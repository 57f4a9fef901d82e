# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node: predicts post-stow bin states, serves PredictStow, scores itself online.

Threads: subscriptions and timers run on the executor (reentrant group) and only decode,
validate and file parts (forest_model.online.tracker); complete topic stows go to a bounded
backlog served by one inference worker thread woken by a condition. PredictStow runs in its own
callback group and takes the model before any queued topic work (PriorityGate), so a call waits
at most for the one topic prediction in progress.
"""

from __future__ import annotations

from collections import deque
import math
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
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from forest_model.bag import BagWriter
from forest_model.bag.schema import TOPICS
from forest_model.errors import ConfigError, ForestError, InvalidInputError
from forest_model.online.engine import ForesightEngine, StowQuery, overlay_path
from forest_model.online.fallback import FALLBACK_MODEL, FallbackMonitor, FallbackRule, mode_name
from forest_model.online.sync import Backlog, LatencyStats, PriorityGate
from forest_model.online.tracker import POST_PARTS, PRE_PARTS, Action, StowTracker
from forest_model.types import StowMode
from forest_model.world.sampling import SamplingConfig
from forest_ros import convert
from forest_ros.lifecycle import run_node
from forest_ros.params import declare_parameters, model_paths, validate_parameter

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
                                           threads=p('torch_threads'),
                                           induct_px_per_m=p('induct_px_per_m') or None,
                                           induct_threshold=p('induct_threshold'))
        self.get_logger().info(f'loaded {self.engine.describe()}')

        self.io_group = ReentrantCallbackGroup()
        self.service_group = MutuallyExclusiveCallbackGroup()
        self.tracker = StowTracker(timeout_s=p('sync_timeout_s'), max_pending=p('max_pending'),
                                   stow_id_of=lambda part: part[0].stow_id)
        self.backlog = Backlog(p('max_backlog'))
        self.gate = PriorityGate()
        self.latency = LatencyStats()
        self._count_lock = threading.Lock()
        self.counts = dict.fromkeys(('events', 'predictions', 'requests', 'scores', 'errors',
                                     'dropped', 'decode_errors', 'rejected', 'notices',
                                     'outcomes', 'backlog_dropped', 'over_budget'), 0)
        self._scores: deque[tuple[float, float]] = deque(maxlen=1000)
        self.fallback = FallbackMonitor(_fallback_rule(p))

        self.writer = None
        self._writer_lock = threading.Lock()
        if p('record_path'):
            self.writer = BagWriter(p('record_path'))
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
                            callback_group=self.service_group)
        self.create_timer(0.25, self.expire_callback, callback_group=self.io_group)
        self.create_timer(p('status_period_s'), self.status_callback, callback_group=self.io_group)
        self.add_on_set_parameters_callback(self.parameters_callback)
        self._worker = threading.Thread(target=self._work_loop, name='foresight-inference',
                                        daemon=True)
        self._worker.start()
        self.get_logger().info('ready')

    # -- parameters ------------------------------------------------------------------------
    def _param(self, name):
        return self.get_parameter(name).value

    def parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            error = validate_parameter('foresight', param.name, param.value)
            if error:
                return SetParametersResult(successful=False, reason=error)
        changed = {param.name: param.value for param in params}
        try:
            rule = _fallback_rule(lambda name: changed.get(name, self._param(name)))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=f'fallback_{exc}')
        if rule != self.fallback.rule:
            before = {mode: self.fallback.comparison(mode).state for mode in StowMode}
            self.fallback.set_rule(rule)
            for mode, state in before.items():
                after = self.fallback.comparison(mode)
                if after.state != state:
                    self.get_logger().info(f'{mode_name(mode)}: self-score state {state} -> '
                                           f'{after.state} under {rule}')
        return SetParametersResult(successful=True)

    def _fallback_for(self, mode: StowMode) -> tuple[str, str] | None:
        """(model, message) of a CP+G answer when mode is answered from CP+G now, else None."""
        if self._param('fallback') != 'auto' or not self.fallback.falls_back(mode):
            return None
        what = mode_name(mode).replace('_', ' ') + 's'
        comparison = self.fallback.comparison(mode)
        return (f'{FALLBACK_MODEL} (fallback: FOREST measured worse on {what})',
                f'answered from {FALLBACK_MODEL}, not {self.engine.name}: '
                + comparison.reason(self.fallback.rule))

    # -- topic input -----------------------------------------------------------------------
    def part_callback(self, part: str, data: bytes) -> None:
        """Decode and validate one message and file it under its stamp; never raises."""
        topic = TOPICS[part]
        received = time.time_ns()
        try:
            msg = convert.decode_message(data, _MSG_CLASSES[topic.msgtype], topic=topic.name)
        except InvalidInputError as exc:
            self._count('decode_errors')
            self._reject(str(exc))
            return
        key = convert.stamp_to_ns(msg.header.stamp)
        now = time.monotonic()
        try:
            value = self._decode(part, msg)
        except (ForestError, ValueError) as exc:
            stow_id = getattr(msg, 'stow_id', '') or self.tracker.stow_id_at(key)
            self._reject(f'{topic.name} at stamp {key}{_of(stow_id)}: {exc}')
            return
        if part == 'outcome':
            self._count('outcomes')
            self._record(topic.name, topic.msgtype, data, received)
            self._act(self.tracker.add_outcome(key, msg.stow_id, msg, now))
            return
        add = self.tracker.add_pre if part in PRE_PARTS else self.tracker.add_post
        self._act(add(key, part, (value, data, received), now))

    def _decode(self, part, msg):
        if part == 'outcome':
            for name in ('lo_before_m', 'lo_after_m'):
                if not math.isfinite(getattr(msg, name)):
                    raise InvalidInputError(f'{name}: not finite ({getattr(msg, name)})')
            return msg
        if part == 'context':
            if not msg.stow_id:
                raise InvalidInputError('stow_id: empty')
            convert.intent_from_msg(msg.intent)   # validates the boxes now
            return msg
        encodings = _RGB if part.endswith('image') else _LABELS
        return convert.image_to_array(msg, field=part, encodings=encodings,
                                      max_pixels=self._param('max_image_pixels'))

    def _act(self, action: Action) -> None:
        """Carry out what the tracker said about a filed part (see StowTracker)."""
        if action.kind in ('predict', 'score'):
            job = (action.kind, action.key, action.parts, action.prediction)
            for kind, key, parts, _ in self.backlog.put(job):
                self._count('backlog_dropped')
                stow_id = parts['context'][0].stow_id if 'context' in parts else (
                    self.tracker.stow_id_at(key))
                reason = (f'backlog full (max_backlog = {self.backlog.max_len}): dropped the '
                          f'oldest queued {kind} of stamp {key}{_of(stow_id)}')
                self._failed(kind, key, parts, reason)
        elif action.kind == 'conflict':
            self._reject(action.message)
            for stow_id in action.stow_ids:
                self._no_prediction(action.key, stow_id, action.message)
        elif action.kind == 'reject':
            self._reject(action.message)
            for stow_id in action.stow_ids:   # a refused context: no prediction; say why
                self._no_prediction(action.key, stow_id, action.message)
        elif action.kind == 'unscored':
            self._unscored(action)
        elif action.kind in ('notice', 'held'):
            self._count('notices')
            self._error(action.message)

    def _unscored(self, action: Action) -> None:
        """A complete post phase that is not scored: warn and publish why."""
        self._reject(action.message)
        score = ForesightScore(stow_id=action.stow_id, success=False, message=action.message)
        score.header.stamp = convert.ns_to_stamp(action.key)
        self.score_pub.publish(score)

    def expire_callback(self) -> None:
        now = time.monotonic()
        for action in self.tracker.release(now):   # post phases whose outcome did not come
            self._act(action)
        for d in self.tracker.expire(now):
            self._count('dropped')
            if d.missing == PRE_PARTS:   # a held post phase whose pre phase never came
                self.get_logger().warning(f'dropped the post phase at stamp {d.key}: {d.reason}')
                continue
            self.get_logger().warning(
                f'dropped incomplete stow at stamp {d.key}{_of(self.tracker.stow_id_at(d.key))}'
                f': {d.reason}; have {list(d.present)}, missing {list(d.missing)}')

    # -- inference (one worker thread) ---------------------------------------------------------
    def _work_loop(self) -> None:
        while True:
            job = self.backlog.get()
            if job is None:
                return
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
        if kind == 'predict':
            held = self.tracker.failed(key)
            context = parts['context'][0]
            self._error(f'stamp {key}{_of(context.stow_id)}: {reason}')
            msg = ForesightResult(header=context.header, stow_id=context.stow_id,
                                  success=False, message=reason, model=self.engine.name)
            self.foresight_pub.publish(msg)
            self._record_msg('/forest/foresight', 'forest_interfaces/msg/ForesightResult', msg)
            if held is not None:
                self._unscored(held)
        else:
            self._error(f'stamp {key}{_of(self.tracker.stow_id_at(key))}: not scored: {reason}')

    def _check_budget(self, k: int, samples: int, steps: int) -> None:
        work, limit = k * samples * steps, self._param('max_work')
        if work > limit:
            self._count('over_budget')
            raise InvalidInputError(f'work K x samples x steps = {k} x {samples} x {steps} = '
                                    f'{work} exceeds max_work = {limit}')

    def _sampling(self, **changes) -> SamplingConfig:
        """The checkpoint's sampling config with the node's sampling parameters (those left at
        their 'checkpoint' value keep the checkpoint's) and the call's steps, samples, seed."""
        p = self._param
        return self.engine.model.sampling.with_(
            direct_strength=p('direct_strength') or None,
            sweep_strength=p('sweep_strength') or None,
            prior_decode={'on': True, 'off': False}.get(p('prior_decode')),
            snap_iou=None if p('snap_iou') < 0 else p('snap_iou'),
            new_snap_iou=None if p('new_snap_iou') < 0 else p('new_snap_iou'), **changes)

    def _no_prediction(self, key: int, stow_id: str, reason: str) -> None:
        """Tell subscribers that this stow gets no prediction, and why."""
        msg = ForesightResult(stow_id=stow_id, success=False, message=reason,
                              model=self.engine.name)
        msg.header.stamp = convert.ns_to_stamp(key)
        self.foresight_pub.publish(msg)

    def _predict_event(self, key: int, parts: dict) -> None:
        context: StowContext = parts['context'][0]
        if not self.tracker.wanted(key):
            return   # withdrawn (duplicate stamp): the failure was published with the warning
        self._count('events')
        steps, samples = self._param('steps'), self._param('samples')
        self._check_budget(1, samples, steps)
        query = StowQuery(
            stow_id=context.stow_id, pre_rgb=parts['pre_image'][0],
            pre_labels=parts['pre_masks'][0], induct_rgb=parts['induct_image'][0],
            props=convert.props_from_msg(context.item),
            bin_width_m=float(context.bin_width_m), bin_height_m=float(context.bin_height_m))
        intent = convert.intent_from_msg(context.intent)
        fallback = self._fallback_for(intent.mode)
        # FOREST predicts every stow, also on fallback: its self-score decides when to switch
        # back. On fallback the CP+G answer is published instead.
        forest = self.engine.predict(query, [intent], sampling=self._sampling(
            steps=steps, samples=samples, seed=self._param('seed')))[0]
        result = forest
        if fallback is not None:
            result = self.engine.predict_baseline(query, [intent])[0]
            result.latency_ms += forest.latency_ms
        after = self.tracker.predicted(key, (query, intent, forest, context), time.monotonic())
        if after.kind == 'withdrawn':
            self._error(f'stamp {key}{_of(context.stow_id)}: prediction withdrawn before it was '
                        'published (duplicate stamp)')
            return
        self.latency.add(result.latency_ms)
        self._count('predictions')
        self._record_parts(parts)   # recorded once the model accepted them: they read back
        header = context.header
        msg = self._result_msg(header, context.stow_id, result, fallback)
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
            self.engine.save_overlay(overlay_path(overlay_dir, key, context.stow_id), overlay)
        self._flush()
        if after.kind == 'score':   # its post phase came first
            self._run_job('score', key, after.parts, after.prediction)
        elif after.kind == 'unscored':
            self._unscored(after)

    def _score_event(self, key: int, parts: dict, prediction) -> None:
        query, intent, result, context = prediction
        self._record_parts(parts)
        score = ForesightScore(header=context.header, stow_id=context.stow_id)
        try:
            s = self.engine.score(query, intent, result, parts['post_image'][0],
                                  parts['post_masks'][0])
        except ForestError as exc:
            score.success, score.message = False, str(exc)
            self.get_logger().warning(f'stamp {key}{_of(context.stow_id)}: not scored: {exc}')
        else:
            score.success = True
            score.n_iou, score.o_iou, score.baseline_n_iou = s.n_iou, s.o_iou, s.baseline_n_iou
            outcome = self.tracker.outcome(key)
            score.dlo_error_m = (result.dlo_m - (outcome.lo_after_m - outcome.lo_before_m)
                                 if outcome is not None else math.nan)
            self._count('scores')
            self._scores.append((s.n_iou, s.baseline_n_iou))
            before = self.fallback.comparison(intent.mode).state
            after = self.fallback.add(intent.mode, s.n_iou, s.baseline_n_iou)
            if after.state != before:
                self.get_logger().info(
                    f'{mode_name(intent.mode)}: self-score state {before} -> {after.state} '
                    f'(fallback: {self._param("fallback")}): {after.reason(self.fallback.rule)}')
        self.score_pub.publish(score)
        self._record_msg('/forest/score', 'forest_interfaces/msg/ForesightScore', score)
        self._flush()

    # -- PredictStow -----------------------------------------------------------------------
    def predict_stow_callback(self, request, response):
        """PredictStow: K candidate intents of one stow, answered as one batch."""
        start = time.perf_counter()
        self._count('requests')
        try:
            query, intents, steps, samples, seed = self._request_query(request)
            fallbacks = [self._fallback_for(intent.mode) for intent in intents]
            forest = [i for i, f in zip(intents, fallbacks) if f is None]
            baseline = [i for i, f in zip(intents, fallbacks) if f is not None]
            with self.gate.hold(urgent=True):   # before any queued topic work
                forest_results = iter(self.engine.predict(
                    query, forest, sampling=self._sampling(steps=steps, samples=samples,
                                                           seed=seed)) if forest else ())
                baseline_results = iter(self.engine.predict_baseline(query, baseline)
                                        if baseline else ())
            results = [next(forest_results) if f is None else next(baseline_results)
                       for f in fallbacks]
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
        response.results = [self._result_msg(request.header, request.stow_id, r, f)
                            for r, f in zip(results, fallbacks)]
        response.success, response.message = True, f'{len(results)} predictions'
        response.latency_ms = (time.perf_counter() - start) * 1e3
        self.latency.add(response.latency_ms)
        return response

    def _request_query(self, request):
        """Validate a PredictStow request against the limits; InvalidInputError names them."""
        k = len(request.candidates)
        max_k = self._param('max_candidates')
        if not 1 <= k <= max_k:
            raise InvalidInputError(f'candidates: K = {k}, expected 1 to {max_k}')
        intents = [convert.intent_from_msg(c, field=f'candidates[{i}]')
                   for i, c in enumerate(request.candidates)]
        steps = int(request.steps) or self._param('steps')
        samples = int(request.samples) or self._param('samples')
        seed = int(request.seed) if request.seed >= 0 else self._param('seed')
        for name, value in (('steps', steps), ('samples', samples)):
            error = validate_parameter('foresight', name, value)
            if error:
                raise InvalidInputError(error)
        self._check_budget(k, samples, steps)
        pixels = self._param('max_image_pixels')
        item_mask = None
        if request.item_mask.height or request.item_mask.width or request.item_mask.data:
            item_mask = convert.image_to_array(request.item_mask, field='item_mask',
                                               encodings=('mono8',), max_pixels=pixels) > 0
        pre_rgb = convert.image_to_array(request.pre_image, field='pre_image', encodings=_RGB,
                                         max_pixels=pixels)
        pre_labels = convert.image_to_array(request.pre_masks, field='pre_masks',
                                            encodings=_LABELS, max_pixels=pixels)
        slots = int(np.count_nonzero(np.bincount(pre_labels.ravel())[1:])) + 1
        mb = k * (slots + 6) * pre_labels.size / 1e6   # slot masks, label (2), probability (4)
        if mb > self._param('max_response_mb'):
            raise InvalidInputError(f'response: K = {k} x {slots} slots x {pre_labels.size} '
                                    f'pixels = {mb:.0f} MB exceeds max_response_mb = '
                                    f'{self._param("max_response_mb")}')
        query = StowQuery(
            stow_id=request.stow_id, pre_rgb=pre_rgb, pre_labels=pre_labels,
            induct_rgb=convert.image_to_array(request.induct_image, field='induct_image',
                                              encodings=_RGB, max_pixels=pixels)
            if item_mask is None else None,
            item_mask=item_mask, props=convert.props_from_msg(request.item),
            bin_width_m=float(request.bin_width_m) or self._param('default_bin_width_m'),
            bin_height_m=float(request.bin_height_m) or self._param('default_bin_height_m'))
        return query, intents, steps, samples, seed

    def _result_msg(self, header, stow_id: str, result,
                    fallback: tuple[str, str] | None = None) -> ForesightResult:
        """A successful result; fallback: the (model, message) of a CP+G answer."""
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
        if fallback is not None:
            msg.model, msg.message = fallback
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
        tracked = self.tracker.counts()
        values = {'model': self.engine.name, 'device': self.engine.device,
                  'latency_p50_ms': f'{pct[50]:.1f}', 'latency_p90_ms': f'{pct[90]:.1f}',
                  'latency_p99_ms': f'{pct[99]:.1f}',
                  'mean_n_iou': f'{sum(n_iou) / len(n_iou):.4f}' if n_iou else 'nan',
                  'mean_baseline_n_iou': f'{sum(base) / len(base):.4f}' if base else 'nan',
                  'backlog': str(len(self.backlog)),
                  'requests_waiting': str(self.gate.urgent_waiting),
                  'pending_sets': str(tracked['pending_sets']),
                  'held_posts': str(tracked['held_posts']),
                  'conflicted_stamps': str(tracked['conflicted_stamps']),
                  'awaiting_outcome': str(tracked['awaiting_outcome']),
                  'fallback': self._param('fallback'),
                  **self._fallback_status(),
                  **{k: str(v) for k, v in self.counts.items()}}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(array)

    def _fallback_status(self) -> dict[str, str]:
        """Per mode: the window's size and means, the bound and the state."""
        out = {}
        for mode in StowMode:
            c, name = self.fallback.comparison(mode), mode_name(mode)
            out.update({
                f'{name}_window_count': str(c.count),
                f'{name}_mean_n_iou': f'{c.mean_n_iou:.4f}',
                f'{name}_mean_baseline_n_iou': f'{c.mean_baseline_n_iou:.4f}',
                f'{name}_difference_upper_bound': f'{c.upper_bound:.4f}',
                f'{name}_state': 'fallback' if self._fallback_for(mode) else 'forest'})
        return out

    def _count(self, name: str) -> None:
        with self._count_lock:
            self.counts[name] += 1

    def _error(self, text: str) -> None:
        self._count('errors')
        self.get_logger().warning(text)

    def _reject(self, text: str) -> None:
        self._count('rejected')
        self._error(text)

    def _record_parts(self, parts: dict) -> None:
        """Record the raw messages of a complete, validated set of parts."""
        for part, (_, data, received) in parts.items():
            self._record(TOPICS[part].name, TOPICS[part].msgtype, data, received)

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
        self.backlog.close()
        self._worker.join(timeout=60)
        with self._writer_lock:
            if self.writer is not None:
                self.writer.close()
                self.writer = None


def _fallback_rule(param) -> FallbackRule:
    """The fallback rule of the node's parameters (param: name -> value)."""
    return FallbackRule(window=param('fallback_window'), min_count=param('fallback_min_count'),
                        confidence=param('fallback_confidence'), margin=param('fallback_margin'))


def _of(stow_id: str) -> str:
    """' (stow 'ID')' for log lines, '' when the stow is not known."""
    return f' (stow {stow_id!r})' if stow_id else ''


def main(argv=None) -> int:
    return run_node('foresight_node', ForesightNode, argv, threads=4)


if __name__ == '__main__':
    sys.exit(main())
