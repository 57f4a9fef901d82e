# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What foresight_node publishes and records: results, failures, DLO, overlays, scores and
its /diagnostics status."""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from forest_interfaces.msg import DloEstimate, ForesightResult, ForesightScore
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from forest_model.online.policy import Answer
from forest_model.online.tracker import Action
from forest_ros import convert
from forest_ros.recorder import Recorder

__all__ = ['ForesightOutputs']

_RESULT = ('/forest/foresight', 'forest_interfaces/msg/ForesightResult')
_DLO = ('/forest/dlo', 'forest_interfaces/msg/DloEstimate')
_SCORE = ('/forest/score', 'forest_interfaces/msg/ForesightScore')


class ForesightOutputs:
    """The node's publishers and its recording."""

    def __init__(self, node: Node, qos: QoSProfile, record_path: str, model: str):
        self.model = model
        self.recorder = Recorder(record_path)
        self.foresight = node.create_publisher(ForesightResult, 'forest/foresight', qos)
        self.dlo = node.create_publisher(DloEstimate, 'forest/dlo', qos)
        self.score = node.create_publisher(ForesightScore, 'forest/score', qos)
        self.overlay = node.create_publisher(Image, 'forest/overlay', qos)
        self.status = node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def answer(self, header: Header, stow_id: str, answer: Answer, overlay) -> None:
        """A topic stow's result, its DLO and overlay, published and recorded."""
        result = answer.result
        msg = convert.result_msg(header, stow_id, result, self.model, answer.fallback)
        dlo = DloEstimate(header=header, stow_id=stow_id, dlo_m=result.dlo_m,
                          dlo_geometric_m=result.dlo_geometric_m)
        for pub, (topic, msgtype), m in ((self.foresight, _RESULT, msg), (self.dlo, _DLO, dlo)):
            pub.publish(m)
            self.recorder.msg(topic, msgtype, m)
        self.overlay.publish(convert.array_to_image(overlay, 'rgb8', header))
        self.recorder.flush()

    def failure(self, stamp_ns: int, stow_id: str, reason: str, header: Header | None = None,
                record: bool = False) -> None:
        """A stow that gets no prediction, and why."""
        msg = ForesightResult(stow_id=stow_id, success=False, message=reason, model=self.model)
        if header is not None:
            msg.header = header
        else:
            msg.header.stamp = convert.ns_to_stamp(stamp_ns)
        self.foresight.publish(msg)
        if record:
            self.recorder.msg(*_RESULT, msg)

    def unscored(self, action: Action) -> None:
        """A complete post phase that is not scored, and why."""
        score = ForesightScore(stow_id=action.stow_id, success=False, message=action.message)
        score.header.stamp = convert.ns_to_stamp(action.key)
        self.score.publish(score)

    def self_score(self, header: Header, stow_id: str, score, dlo_error_m: float,
                   error: str | None) -> None:
        """The online score of a prediction (score: the engine's SelfScore, None on error)."""
        msg = ForesightScore(header=header, stow_id=stow_id, success=error is None)
        if error is None:
            msg.n_iou, msg.o_iou, msg.baseline_n_iou = score.n_iou, score.o_iou, \
                score.baseline_n_iou
            msg.dlo_error_m = dlo_error_m
        else:
            msg.message = error
        self.score.publish(msg)
        self.recorder.msg(*_SCORE, msg)
        self.recorder.flush()

    def diagnostics(self, node: Node, values: Mapping[str, str], hardware_id: str,
                    ok: bool) -> None:
        status = DiagnosticStatus(name='forest_ros: foresight_node', message='serving',
                                  hardware_id=hardware_id,
                                  level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = node.get_clock().now().to_msg()
        self.status.publish(array)

    def close(self) -> None:
        self.recorder.close()
