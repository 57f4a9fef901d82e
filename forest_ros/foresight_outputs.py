# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What foresight_node publishes, records and logs: results, failures, DLO, overlays, scores
(the plain data of ``forest_model.online.serving``, as messages) and its /diagnostics status."""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from forest_interfaces.msg import DloEstimate, ForesightResult, ForesightScore
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image

from forest_model.online.serving import Failure, Prediction, Score, Unscored
from forest_ros import convert
from forest_ros.recorder import Recorder

__all__ = ['ForesightOutputs']

_RESULT = ('/forest/foresight', 'forest_interfaces/msg/ForesightResult')
_DLO = ('/forest/dlo', 'forest_interfaces/msg/DloEstimate')
_SCORE = ('/forest/score', 'forest_interfaces/msg/ForesightScore')
_OVERLAY = ('/forest/overlay', 'sensor_msgs/msg/Image')


class ForesightOutputs:
    """The node's publishers, its recording and its log: the sink of its topic stows
    (``forest_model.online.serving.Sink``), each result turned into its messages."""

    def __init__(self, node: Node, qos: QoSProfile, record_path: str, model: str):
        self.model, self.log = model, node.get_logger()
        self.recorder = Recorder(record_path)
        self.foresight = node.create_publisher(ForesightResult, 'forest/foresight', qos)
        self.dlo = node.create_publisher(DloEstimate, 'forest/dlo', qos)
        self.score_pub = node.create_publisher(ForesightScore, 'forest/score', qos)
        self.overlay = node.create_publisher(Image, 'forest/overlay', qos)
        self.status = node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def warning(self, text: str) -> None:
        self.log.warning(text)

    def info(self, text: str) -> None:
        self.log.info(text)

    def record(self, parts: dict) -> None:
        """The raw messages of a stow's parts."""
        self.recorder.parts(parts)

    def prediction(self, p: Prediction) -> None:
        """A topic stow's result, its DLO and overlay, published and recorded."""
        header, stow_id, result = p.context.header, p.context.stow_id, p.answer.result
        msg = convert.result_msg(header, stow_id, result, self.model, p.answer.fallback)
        dlo = DloEstimate(header=header, stow_id=stow_id, dlo_m=result.dlo_m,
                          dlo_geometric_m=result.dlo_geometric_m)
        overlay = convert.array_to_image(p.overlay, 'rgb8', header)
        for pub, (topic, msgtype), m in ((self.foresight, _RESULT, msg), (self.dlo, _DLO, dlo),
                                         (self.overlay, _OVERLAY, overlay)):
            pub.publish(m)
            self.recorder.msg(topic, msgtype, m)
        self.recorder.flush()

    def failure(self, f: Failure) -> None:
        """A stow that gets no prediction, and why."""
        msg = ForesightResult(stow_id=f.stow_id, success=False, message=f.reason,
                              model=self.model)
        if f.context is not None:
            msg.header = f.context.header
        else:
            msg.header.stamp = convert.ns_to_stamp(f.key)
        self.foresight.publish(msg)
        if f.record:
            self.recorder.msg(*_RESULT, msg)

    def unscored(self, u: Unscored) -> None:
        """A complete post phase that is not scored, and why."""
        score = ForesightScore(stow_id=u.stow_id, success=False, message=u.reason)
        score.header.stamp = convert.ns_to_stamp(u.key)
        self.score_pub.publish(score)

    def score(self, s: Score) -> None:
        """The online score of a prediction (or why it could not be scored)."""
        got = s.scored
        msg = ForesightScore(header=s.context.header, stow_id=s.context.stow_id,
                             success=got.error is None)
        if got.error is None:
            msg.n_iou, msg.o_iou, msg.baseline_n_iou = got.score.n_iou, got.score.o_iou, \
                got.score.baseline_n_iou
            msg.dlo_error_m = got.dlo_error_m
        else:
            msg.message = got.error
        self.score_pub.publish(msg)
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
