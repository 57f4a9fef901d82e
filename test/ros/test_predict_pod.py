# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""PredictPod's checks: every refused request names what is wrong (a real foresight node in
this process, its PredictPod handler called directly), a good one is answered in request
order; and the grouping of candidates by bin (forest_model.online.pod_inputs)."""

import math
from pathlib import Path

from forest_interfaces.msg import BinState
from forest_interfaces.srv import PredictPod
import numpy as np
import pytest
from rclpy.parameter import Parameter

from forest_model.bag import iter_pod_stows
from forest_model.errors import InvalidInputError
from forest_model.online.pod_inputs import group_by_bin, propose_for_bin
from forest_model.types import StowIntent, StowMode
from forest_ros import convert
from forest_ros.foresight_node import ForesightNode
from forest_ros.pod_service import PodService

REPO_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'sample_pod'


def _intent(x: float) -> StowIntent:
    return StowIntent(StowMode.DIRECT_INSERT, (x, 0.2, x + 0.1, 1.0), None)


def test_group_by_bin_checks_and_restores_request_order():
    intents = [_intent(0.1 * k) for k in range(5)]
    groups = group_by_bin(intents, [2, 0, 2, 0, 2], 3, max_candidates=8)
    assert groups.bins == [0, 2] and groups.positions == [[1, 3], [0, 2, 4]]
    assert groups.in_request_order([['a1', 'a3'], ['b0', 'b2', 'b4']]) == [
        'b0', 'a1', 'b2', 'a3', 'b4']
    for args, match in (((intents, [0] * 4, 3), 'candidate_bin: 4 entries'),
                        ((intents, [0, 1, 2, 3, 0], 3), r'candidate_bin\[3\]: 3'),
                        ((intents, [0] * 5, 0), 'bins: 0'),
                        ((intents, [0] * 5, 33), 'bins: 33'),
                        (([], [], 3), 'candidates: 0')):
        with pytest.raises(InvalidInputError, match=match):
            group_by_bin(*args, max_candidates=8)
    with pytest.raises(InvalidInputError, match='max_pod_candidates'):
        group_by_bin(intents, [0] * 5, 1, max_candidates=4)


@pytest.fixture(scope='module')
def pod():
    return next(iter(iter_pod_stows(REPO_BAG)))


def _request(pod, bins=2, per_bin=2) -> PredictPod.Request:
    request = PredictPod.Request(stow_id=pod.stow_id, steps=1, samples=1, seed=0)
    request.induct_image = convert.array_to_image(pod.induct_rgb, 'rgb8')
    request.item = convert.props_to_msg(pod.props)
    request.bins = [BinState(bin_id=b.bin_id,
                             pre_image=convert.array_to_image(b.pre_rgb, 'rgb8'),
                             pre_masks=convert.array_to_image(b.pre_labels, 'mono16'),
                             bin_width_m=b.bin_width_m, bin_height_m=b.bin_height_m)
                    for b in pod.bins[:bins]]
    candidates, owners = [], []
    for g, b in enumerate(pod.bins[:bins]):
        intents = propose_for_bin(b.pre_rgb, b.pre_labels, pod.induct_rgb, induct_px_per_m=400.0,
                                  threshold=40.0, bin_width_m=b.bin_width_m,
                                  bin_height_m=b.bin_height_m, positions=5, sweeps=3)[:per_bin]
        candidates += [convert.intent_to_msg(i) for i in intents]
        owners += [g] * len(intents)
    request.candidates, request.candidate_bin = candidates, owners
    return request


def test_predict_pod_refuses_bad_requests_and_answers_good_ones(ros_context, world_checkpoint,
                                                                pod):
    node = ForesightNode(context=ros_context, parameter_overrides=[
        Parameter('model_path', value=str(world_checkpoint)),
        Parameter('max_pod_candidates', value=6)])
    service = PodService(node)
    try:
        def answer(request):
            return service(request, PredictPod.Response())

        good = _request(pod)
        got = answer(good)
        assert got.success, got.message
        assert len(got.results) == len(good.candidates) == 4
        for k, (result, sent) in enumerate(zip(got.results, good.candidates)):   # in order
            assert list(result.intent.placement_box) == list(sent.placement_box)
            own = good.bins[good.candidate_bin[k]].pre_image   # at its own bin's image size
            assert (result.label_image.width, result.label_image.height) == (own.width,
                                                                             own.height)

        def refused(change, match):
            request = _request(pod)
            change(request)
            reply = answer(request)
            assert not reply.success and match in reply.message, (match, reply.message)

        refused(lambda r: setattr(r.bins[1], 'bin_width_m', math.nan),
                'bins[1].bin_width_m: expected meters')
        refused(lambda r: setattr(r.bins[0], 'bin_height_m', 50.0), 'bins[0].bin_height_m')
        refused(lambda r: setattr(r, 'candidate_bin', [0, 0, 1, 2]), 'candidate_bin[3]: 2')
        refused(lambda r: setattr(r, 'candidate_bin', [0, 0, 1]), 'candidate_bin: 3 entries')
        refused(lambda r: setattr(r.bins[1].pre_masks, 'encoding', 'rgb8'),
                'bins[1].pre_masks')
        refused(lambda r: setattr(r.bins[0], 'pre_masks', convert.array_to_image(
            np.zeros((8, 8), np.uint16), 'mono16')), 'bins[0].pre_masks: size (8, 8) differs')
        refused(lambda r: setattr(r.bins[0].pre_image, 'data', b'\0' * 7), 'bins[0].pre_image')
        refused(lambda r: setattr(r, 'candidates', r.candidates * 2) or setattr(
            r, 'candidate_bin', list(r.candidate_bin) * 2), 'candidates: 8, expected 1 to 6')
        refused(lambda r: setattr(r, 'bins', list(r.bins) * 17), 'bins: 34, expected 1 to 32')
        refused(lambda r: setattr(r, 'samples', 10_000), 'samples')
        refused(lambda r: setattr(r, 'induct_image', convert.array_to_image(
            np.zeros((4, 4), np.uint8), 'mono8')), 'induct_image')
        assert answer(good).success   # and it keeps serving
    finally:
        node.close()
        node.destroy_node()
