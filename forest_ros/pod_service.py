# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""foresight_node's PredictPod handler: every bin of a pod request decoded and checked, then
one batched ``ForesightEngine.predict_pod`` call (through ``ServingPolicy.answer_pod``) for
every candidate of every bin. Any failure is an answer with success=false and the reason;
the handler never raises.
"""

from __future__ import annotations

import time

from forest_interfaces.srv import PredictPod
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from forest_model.errors import ForestError, InvalidInputError
from forest_model.online.engine import StowQuery
from forest_model.online.pod_inputs import MAX_POD_BINS, check_pod_query
from forest_model.world.sampling import SamplingConfig
from forest_ros import convert
from forest_ros.params import node_sampling

__all__ = ['PodService', 'pod_queries']


def pod_queries(request, bins: list[int], *, max_pixels: int) -> list[StowQuery]:
    """The StowQuery of each named bin of a PredictPod request (the induct image decoded
    once); InvalidInputError naming the field, e.g. 'bins[2].pre_masks'."""
    induct = convert.image_to_array(request.induct_image, field='induct_image',
                                    encodings=convert.RGB_ENCODINGS, max_pixels=max_pixels)
    props = convert.props_from_msg(request.item)
    out = []
    for b in bins:
        msg, field = request.bins[b], f'bins[{b}].'
        rgb = convert.image_to_array(msg.pre_image, field=field + 'pre_image',
                                     encodings=convert.RGB_ENCODINGS, max_pixels=max_pixels)
        labels = convert.image_to_array(msg.pre_masks, field=field + 'pre_masks',
                                        encodings=convert.LABEL_ENCODINGS,
                                        max_pixels=max_pixels)
        width, height = float(msg.bin_width_m), float(msg.bin_height_m)
        check_pod_query(rgb, labels, width, height, field=field)
        out.append(StowQuery(f'{request.stow_id}/{msg.bin_id or b}', rgb, labels, induct,
                             props, width, height))
    return out


class PodService:
    """The PredictPod service of a foresight node: ``node.policy`` checks and answers, the
    node's priority gate (``node.gate``) is held around the prediction, and the counters,
    latency statistics and log of its serving (``node.serving``) get each request."""

    def __init__(self, node):
        self.node = node

    def serve(self, name: str) -> None:
        """Create the service on the node, in a callback group of its own."""
        self.node.create_service(PredictPod, name, self,
                                 callback_group=MutuallyExclusiveCallbackGroup())

    def defaults(self) -> SamplingConfig:
        """The node's steps, samples and seed (of requests that give 0)."""
        return node_sampling(lambda n: self.node.get_parameter(n).value,
                             self.node.engine.model.sampling)

    def __call__(self, request, response):
        start, node, policy = time.perf_counter(), self.node, self.node.policy
        node.serving.counts.add('requests')
        try:
            if len(request.bins) > MAX_POD_BINS:
                raise InvalidInputError(f'bins: {len(request.bins)}, expected 1 to '
                                        f'{MAX_POD_BINS}')
            intents = [convert.intent_from_msg(c, field=f'candidates[{i}]')
                       for i, c in enumerate(request.candidates)]
            groups, sampling = policy.pod_request(
                len(request.bins), list(request.candidate_bin), intents, steps=request.steps,
                samples=request.samples, seed=request.seed, defaults=self.defaults())
            queries = pod_queries(request, groups.bins,
                                  max_pixels=policy.limits.max_image_pixels)
            results = policy.answer_pod(queries, groups, sampling,
                                        hold=node.gate.hold(urgent=True))
        except Exception as exc:  # noqa: BLE001 - the node keeps serving whatever happens
            internal = not isinstance(exc, ForestError)
            text = f'{type(exc).__name__}: {exc}' if internal else str(exc)
            node.serving.warn(f'PredictPod {request.stow_id!r}: {text}')
            response.success = False
            response.message = f'internal error: {text}' if internal else text
        else:
            response.results = [convert.result_msg(request.header, request.stow_id, r,
                                                   node.engine.name) for r in results]
            response.success = True
            response.message = f'{len(results)} predictions in {len(groups.bins)} bins'
            node.serving.latency.add((time.perf_counter() - start) * 1e3)
        response.latency_ms = (time.perf_counter() - start) * 1e3
        return response
