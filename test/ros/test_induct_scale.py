# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""induct_px_per_m describes a cell's induct camera: the scale the node reads item sizes with
(a real node, in this process; PredictStow answered through its callback)."""

from forest_interfaces.srv import PredictStow
import pytest
from rclpy.parameter import Parameter

from forest_model.bag import iter_events
from forest_ros import convert
from forest_ros.foresight_node import ForesightNode

from .stows import predict_request


def test_induct_scale_changes_what_the_node_accepts(ros_context, world_checkpoint,
                                                    sample_test_bag):
    event = next(iter(iter_events(sample_test_bag)))
    answers = {}
    for scale in (400.0, 800.0, 20.0):
        node = ForesightNode(context=ros_context, parameter_overrides=[
            Parameter('model_path', value=str(world_checkpoint)),
            Parameter('induct_px_per_m', value=scale)])
        try:
            assert node.engine.stage1.induct_px_per_m == scale
            answers[scale] = node.predict_stow_callback(
                predict_request(event, 'scale', [event.intent]), PredictStow.Response())
        finally:
            node.close()   # as run_node does: the inference thread ends
            node.destroy_node()
    assert answers[400.0].success and answers[800.0].success, answers[800.0].message
    # At 800 px/m the same induct pixels are a smaller item than at the default 400.
    new_item = {s: convert.image_to_array(answers[s].results[0].slot_masks[0], field='new',
                                          encodings=('mono8',)).astype(bool).sum()
                for s in (400.0, 800.0)}
    assert 0 < new_item[800.0] < new_item[400.0], new_item
    # At 20 px/m the item is metres long: refused, naming the reason.
    assert not answers[20.0].success and 'larger than the bin' in answers[20.0].message
    with pytest.raises(ValueError, match='induct_px_per_m'):
        ForesightNode(context=ros_context,
                      parameter_overrides=[Parameter('induct_px_per_m', value=-1.0)])
