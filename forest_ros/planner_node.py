# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""planner_node: a reference stow planner that asks foresight_node before every stow.

For each incoming stow (context, pre-stow image and masks, induct image) it proposes
candidate intents (direct inserts in free gaps, sweeps; ``planning.plan_inputs`` on the
``plan_grid_px`` grid), calls PredictStow once with all of them, picks the best under its
objective (``forest_model.planning.Objective`` from the parameters ``objective``,
``confidence_weight`` and ``sweep_cost_m``: the learned or geometric predicted DLO, plus
confidence, less a cost per sweep) and publishes its choice with a reason.

Pod mode: for each PodStow on pod/stow (one item, several bins) it proposes the candidates of
every bin (a bin that cannot be planned is skipped, its reason logged), calls PredictPod once
with all of them and picks the bin and the intent (``planning.choose_pod``; pod_planner).

Every stow and pod stow gets exactly one planner/choice: a choice, or success=false with the
reason (cannot plan, service not available, the call failed, or no answer within
``deadline_s``). Calls are asynchronous; a timer answers the ones past their deadline, so no
callback ever waits.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import NamedTuple

from forest_interfaces.msg import ItemDimensions, PlannerChoice, PodStow, StowContext
from forest_interfaces.srv import PredictPod, PredictStow
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from forest_model.bag.schema import TOPICS
from forest_model.errors import ForestError, InvalidInputError
from forest_model.online.pod_inputs import propose_for_bin
from forest_model.online.sync import Counts, EventSynchronizer
from forest_model.online.tracker import OPTIONAL_PARTS, PRE_PARTS
from forest_model.planning import Objective, choose
from forest_model.stage1.build import Stage1Config, induct_px_per_m
from forest_ros import convert
from forest_ros.lifecycle import run_node
from forest_ros.params import (
    declare_parameters,
    setting_values,
    station_parts,
    validate_parameter,
)
from forest_ros.pod_planner import PodPlan, plan_pod, pod_choice, pod_request

#: the message class of each part it subscribes to.
_CLASSES = {'context': StowContext, 'dimensions': ItemDimensions}
_DEADLINE_CHECK_S = 0.1


class PendingCall(NamedTuple):
    """A PredictStow (or PredictPod) call waiting for its answer."""

    context: StowContext | PodStow
    intents: list
    start: float      # time.perf_counter() at the send: the round trip's start
    complete: float   # time.monotonic() when the stow was complete
    deadline: float   # time.monotonic() past which the stow is answered without the server
    client: object = None        # the client it was sent with (None: the PredictStow one)
    pod: PodPlan | None = None   # a pod stow's plan


class PlannerNode(Node):
    """Proposes candidates, calls PredictStow once per stow, publishes the choice."""

    def __init__(self, **kwargs):
        super().__init__('planner_node', **kwargs)
        declare_parameters(self, 'planner')
        self.add_on_set_parameters_callback(self.parameters_callback)
        self.group = ReentrantCallbackGroup()
        qos = QoSProfile(depth=self._p('queue_depth'), reliability=ReliabilityPolicy.RELIABLE)
        self.sync = EventSynchronizer(PRE_PARTS + station_parts(self._p),
                                      timeout_s=self._p('sync_timeout_s'),
                                      max_pending=self._p('max_pending'))
        #: optional parts ignored (the cell has none) and filed as absent (they failed).
        self.counts = Counts(('ignored', 'unusable_parts'))
        for part in PRE_PARTS + OPTIONAL_PARTS:
            cls = _CLASSES.get(part, Image)
            self.create_subscription(cls, TOPICS[part].name.lstrip('/'),
                                     lambda data, part=part, cls=cls:
                                     self.part_callback(part, cls, data), qos,
                                     callback_group=self.group, raw=True)
        self.create_subscription(PodStow, TOPICS['pod_stow'].name.lstrip('/'),
                                 self.pod_callback, qos, callback_group=self.group, raw=True)
        self.client = self.create_client(PredictStow, self._p('service_name'),
                                         callback_group=self.group)
        self.pod_client = self.create_client(PredictPod, self._p('pod_service_name'),
                                             callback_group=self.group)
        self.choice_pub = self.create_publisher(PlannerChoice, 'planner/choice', qos)
        self.create_timer(0.5, self.expire_callback, callback_group=self.group)
        self._calls: dict = {}   # future -> PendingCall
        self._calls_lock = threading.Lock()
        self.create_timer(_DEADLINE_CHECK_S, self.deadline_callback, callback_group=self.group)
        self.px_per_m = induct_px_per_m(Stage1Config(induct_px_per_m=self._p('induct_px_per_m')))
        self.planned = 0
        self._choices = None
        if self._p('choices_path'):
            self._choices = open(self._p('choices_path'), 'a', encoding='utf-8')  # noqa: SIM115
            self._choices_lock = threading.Lock()

    def _p(self, name):
        return self.get_parameter(name).value

    def parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            error = validate_parameter('planner', param.name, param.value)
            if error:
                return SetParametersResult(successful=False, reason=error)
        return SetParametersResult(successful=True)

    def objective(self, prefix: str = '') -> Objective:
        """The choice rule of the current parameters (prefix 'pod_': of pod stows)."""
        return Objective(**setting_values('planner', Objective, self._p, prefix=prefix))

    def part_callback(self, part: str, cls, data: bytes) -> None:
        """File one part of a stow; an optional part of the induct station is ignored where
        the cell has none, and filed as absent where it fails (the stow goes on without it)."""
        if part not in self.sync.required:
            return self.counts.add('ignored')
        optional, stamp = part in OPTIONAL_PARTS, convert.raw_stamp_ns(data)
        try:
            msg = convert.decode_message(data, cls, topic=TOPICS[part].name)
        except InvalidInputError as exc:
            if optional and stamp is not None:
                return self._absent(stamp, part, str(exc))
            return self.get_logger().warning(str(exc))
        key = convert.stamp_to_ns(msg.header.stamp)
        if optional:
            try:   # checked now: a request must not fail for it
                convert.decode_part(part, msg, max_pixels=convert.MAX_IMAGE_PIXELS)
            except (ForestError, ValueError) as exc:
                return self._absent(key, part, f'{TOPICS[part].name}: {exc}')
        self._file(key, part, msg)

    def _absent(self, key: int, part: str, why: str) -> None:
        self.counts.add('unusable_parts')
        self.get_logger().warning(f'{why}; {part} at stamp {key} filed as absent: the stow '
                                  'goes on without it')
        self._file(key, part, None)

    def _file(self, key: int, part: str, msg) -> None:
        complete, dropped = self.sync.add(key, part, msg, time.monotonic())
        for d in dropped:
            self.get_logger().warning(f'dropped stow at stamp {d.key}: {d.reason}')
        if complete is not None:
            self.plan(complete)

    def expire_callback(self) -> None:
        for d in self.sync.expire(time.monotonic()):
            self.get_logger().warning(f'dropped stow at stamp {d.key}: missing {list(d.missing)}')

    def plan(self, parts: dict) -> None:
        complete = time.monotonic()
        context: StowContext = parts['context']
        try:
            pre_rgb = convert.image_to_array(parts['pre_image'], field='pre_image',
                                             encodings=('rgb8', 'bgr8'))
            labels = convert.image_to_array(parts['pre_masks'], field='pre_masks',
                                            encodings=('mono16', 'mono8'))
            induct = convert.image_to_array(parts['induct_image'], field='induct_image',
                                            encodings=('rgb8', 'bgr8'))
            views = self._p('item_views')   # what of the station is read (Stage1Config)
            side = parts.get('induct_side_image') if 'side' in views else None
            dims = parts.get('dimensions') if 'dimensions' in views else None
            intents = propose_for_bin(
                pre_rgb, labels, induct, induct_px_per_m=self.px_per_m,
                threshold=self._p('induct_threshold'), bin_width_m=context.bin_width_m,
                bin_height_m=context.bin_height_m, positions=self._p('positions'),
                sweeps=self._p('sweeps'), resolution=self._p('plan_grid_px'),
                side_rgb=None if side is None else convert.image_to_array(
                    side, field='induct_side_image', encodings=('rgb8', 'bgr8')),
                dimensions=None if dims is None else convert.dimensions_of(
                    dims, field='dimensions'))
        except ForestError as exc:
            self._publish_failure(context, f'cannot plan: {exc}')
            return
        request = PredictStow.Request(header=context.header, stow_id=context.stow_id,
                                      pre_image=parts['pre_image'],
                                      pre_masks=parts['pre_masks'],
                                      induct_image=parts['induct_image'], item=context.item,
                                      bin_width_m=context.bin_width_m,
                                      bin_height_m=context.bin_height_m,
                                      steps=self._p('steps'), samples=self._p('samples'),
                                      seed=0)
        for part in OPTIONAL_PARTS:   # the request's fields are named as the parts
            if parts.get(part) is not None:
                setattr(request, part, parts[part])
        request.candidates = [convert.intent_to_msg(i) for i in intents]
        self._send(self.client, request, context, intents, complete)

    def pod_callback(self, data: bytes) -> None:
        """A pod stow: plan every bin, one PredictPod call (bad bytes: a warning)."""
        try:
            msg = convert.decode_message(data, PodStow, topic=TOPICS['pod_stow'].name)
        except InvalidInputError as exc:
            self.get_logger().warning(str(exc))
            return
        complete = time.monotonic()
        try:
            plan = plan_pod(msg, induct_px_per_m=self.px_per_m,
                            threshold=self._p('induct_threshold'),
                            positions=self._p('positions'), sweeps=self._p('sweeps'),
                            resolution=self._p('plan_grid_px'))
        except ForestError as exc:
            self._publish_failure(msg, f'cannot plan: {exc}')
            return
        for why in plan.skipped:
            self.get_logger().warning(f'{msg.stow_id}: skipped {why}')
        request = pod_request(plan, steps=self._p('steps'), samples=self._p('samples'))
        self._send(self.pod_client, request, msg, plan.intents, complete, plan)

    def _send(self, client, request, context, intents, complete: float,
              pod: PodPlan | None = None) -> None:
        if not client.service_is_ready():
            self._publish_failure(context, f'{client.srv_type.__name__} service not available')
            return
        start = time.perf_counter()
        # the send is outside the lock: a DDS write to a server that just died can take a
        # while, and the deadline timer must not wait for it
        future = client.call_async(request)
        with self._calls_lock:
            self._calls[future] = PendingCall(context, intents, start, complete,
                                              complete + self._p('deadline_s'), client, pod)
        future.add_done_callback(self.answer_callback)   # runs at once if already done

    def deadline_callback(self) -> None:
        """Answer every call past its deadline with success=false, and forget it."""
        now = time.monotonic()
        with self._calls_lock:
            late = [(f, c) for f, c in self._calls.items() if c.deadline <= now]
            for future, _ in late:
                del self._calls[future]
        for future, call in late:
            client = call.client or self.client
            client.remove_pending_request(future)
            future.cancel()
            self._publish_failure(call.context, f'{client.srv_type.__name__}: no answer '
                                  f'within deadline_s = '
                                  f'{self._p("deadline_s"):g} s (answered '
                                  f'{time.monotonic() - call.complete:.2f} s after the stow '
                                  f'was complete)')

    def answer_callback(self, future) -> None:
        with self._calls_lock:
            call = self._calls.pop(future, None)
        if call is None or future.cancelled():
            return   # answered already, as past its deadline
        context, intents, start = call.context, call.intents, call.start
        response = future.result()
        if response is None or not response.success:
            why = 'no answer' if response is None else response.message
            name = (call.client or self.client).srv_type.__name__
            self._publish_failure(context, f'{name} failed: {why}')
            return
        if call.pod is not None:
            return self._answer_pod(call, response)
        dlo = [r.dlo_m for r in response.results]
        geometric = [r.dlo_geometric_m for r in response.results]
        conf = [r.confidence for r in response.results]
        try:
            objective = self.objective()
            choice = choose(intents, dlo, conf, dlo_geometric_m=geometric, objective=objective)
        except ForestError as exc:
            self._publish_failure(context, str(exc))
            return
        ranked = objective.ranked(dlo, geometric)
        msg = PlannerChoice(header=context.header, stow_id=context.stow_id, success=True,
                            chosen_index=choice.index,
                            chosen=response.results[choice.index].intent,
                            candidates=[r.intent for r in response.results],
                            candidate_dlo_m=ranked, candidate_confidence=conf,
                            reason=choice.reason)
        round_trip_ms = (time.perf_counter() - start) * 1e3
        msg.message = f'round trip {round_trip_ms:.0f} ms'
        self.choice_pub.publish(msg)
        self._log_choice({'stow_id': context.stow_id, 'success': True,
                          'chosen_index': choice.index, 'candidates': len(intents),
                          'modes': [int(i.mode) for i in intents],
                          'dlo_m': [float(v) for v in dlo],
                          'dlo_geometric_m': [float(v) for v in geometric],
                          'confidence': [float(v) for v in conf],
                          'objective': objective.to_dict(),
                          'round_trip_ms': round_trip_ms, 'reason': choice.reason})
        self.planned += 1
        self.get_logger().info(f'{context.stow_id}: {choice.reason}')

    def _answer_pod(self, call: PendingCall, response) -> None:
        try:
            msg, record = pod_choice(call.pod, response, self.objective('pod_'),
                                     value_path=self._p('value_model_path'))
        except ForestError as exc:
            self._publish_failure(call.context, str(exc))
            return
        record['round_trip_ms'] = round_trip_ms = (time.perf_counter() - call.start) * 1e3
        msg.message = f'round trip {round_trip_ms:.0f} ms'
        self.choice_pub.publish(msg)
        self._log_choice(record)
        self.planned += 1
        self.get_logger().info(f'{msg.stow_id}: {msg.reason}')

    def _log_choice(self, record: dict) -> None:
        if self._choices is not None:
            with self._choices_lock:
                self._choices.write(json.dumps(record) + '\n')
                self._choices.flush()

    def close(self) -> None:
        if self._choices is not None:
            self._choices.close()
            self._choices = None

    def _publish_failure(self, context, message: str) -> None:
        self.get_logger().warning(f'{context.stow_id}: {message}')
        self._log_choice({'stow_id': context.stow_id, 'success': False, 'reason': message})
        self.choice_pub.publish(PlannerChoice(header=context.header, stow_id=context.stow_id,
                                              success=False, message=message))


def main(argv=None) -> int:
    # one thread: every callback is short and never waits (calls are asynchronous)
    return run_node('planner_node', PlannerNode, argv, threads=1)


if __name__ == '__main__':
    sys.exit(main())
