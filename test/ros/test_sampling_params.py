# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node's sampling parameters: the checkpoint's sampling config unless set, then
validated and applied to every prediction (a real node, in this process)."""

from rclpy.parameter import Parameter

from forest_model.world.model import WorldModel
from forest_ros.foresight_node import ForesightNode


def test_sampling_parameters_override_the_checkpoints(ros_context, world_checkpoint):
    shipped = WorldModel.load(world_checkpoint).sampling
    node = ForesightNode(context=ros_context)
    try:
        assert node.policy.sampling(steps=3) == shipped.with_(steps=3)     # all left at default
    finally:
        node.close()   # as run_node does: the inference thread ends
        node.destroy_node()
    node = ForesightNode(context=ros_context, parameter_overrides=[
        Parameter('direct_strength', value=1.0), Parameter('sweep_strength', value=0.5),
        Parameter('prior_decode', value='off'), Parameter('snap_iou', value=0.0),
        Parameter('new_snap_iou', value=0.4)])
    try:
        got = node.policy.sampling(steps=4, samples=2, seed=7)
        assert got == shipped.with_(steps=4, samples=2, seed=7, direct_strength=1.0,
                                    sweep_strength=0.5, prior_decode=False, snap_iou=0.0,
                                    new_snap_iou=0.4)
        for name, bad in (('snap_iou', 1.5), ('new_snap_iou', -0.5), ('direct_strength', 2.0),
                          ('prior_decode', 'yes')):
            result = node.set_parameters([Parameter(name, value=bad)])[0]
            assert not result.successful and 'must be' in result.reason, (name, result)
        assert node.set_parameters([Parameter('snap_iou', value=0.9)])[0].successful
        assert node.policy.sampling().snap_iou == 0.9
    finally:
        node.close()   # as run_node does: the inference thread ends
        node.destroy_node()
