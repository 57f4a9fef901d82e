# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""planner_node's objective parameters: declared with the planner's rule as default, validated
at start and on change, applied to the choice and recorded in choices_path (a real node, in
this process; the PredictStow answer is handed to its callback)."""

import json
import time

from forest_interfaces.msg import ForesightResult, StowContext
from forest_interfaces.srv import PredictStow
import numpy as np
import pytest
from rclpy.parameter import Parameter

from forest_model.planning import PLANNER_OBJECTIVE, Objective, propose_candidates
from forest_model.types import StowMode
from forest_ros import convert
from forest_ros.planner_node import PendingCall, PlannerNode

R = 64


class _Answered:
    """A PredictStow future that has its response."""

    def __init__(self, response):
        self.response = response

    def cancelled(self):
        return False

    def result(self):
        return self.response


def _answer(node, stow_id, learned, geometric):
    """Hand node a PredictStow answer for a direct insert and three sweeps; its choice."""
    slots = np.zeros((2, R, R), bool)
    slots[1, 20:, :10] = True
    item = np.zeros((R, R), bool)
    item[22:42, 28:36] = True
    intents = propose_candidates(slots, item, positions=1, sweeps=3)
    assert [i.mode for i in intents] == [StowMode.DIRECT_INSERT] + [StowMode.SWEEP_INSERT] * 3
    results = [ForesightResult(stow_id=stow_id, success=True, intent=convert.intent_to_msg(i),
                               dlo_m=dl, dlo_geometric_m=dg, confidence=0.5)
               for i, dl, dg in zip(intents, learned, geometric)]
    future = _Answered(PredictStow.Response(success=True, results=results))
    node._calls[future] = PendingCall(StowContext(stow_id=stow_id), intents, time.perf_counter(),
                                      time.monotonic(), time.monotonic() + 5)
    node.answer_callback(future)


def test_objective_parameters_are_declared_with_the_planners_rule(ros_context):
    node = PlannerNode(context=ros_context)
    try:
        assert node.get_parameter('objective').value == 'geometric'
        assert node.get_parameter('sweep_cost_m').value == 0.0
        assert node.objective() == PLANNER_OBJECTIVE
        for name, bad in (('objective', 'best'), ('sweep_cost_m', -0.01),
                          ('sweep_cost_m', float('inf')), ('confidence_weight', -1.0)):
            result = node.set_parameters([Parameter(name, value=bad)])[0]
            assert not result.successful and result.reason.startswith(f'{name}: must be'), \
                (name, result.reason)
        assert node.objective() == PLANNER_OBJECTIVE
        assert node.set_parameters([Parameter('objective', value='learned'),
                                    Parameter('sweep_cost_m', value=0.05)])[0].successful
        assert node.objective() == Objective('learned', 0.02, 0.05)
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match='parameter objective: must be one of'):
        PlannerNode(context=ros_context, parameter_overrides=[
            Parameter('objective', value='oracle')])


def test_the_choice_follows_the_objective_and_choices_path_records_it(ros_context, tmp_path):
    path = tmp_path / 'choices.jsonl'
    learned, geometric = [-0.09, -0.05, -0.10, -0.10], [-0.09, -0.10, -0.06, -0.10]
    for name, overrides in (('learned', [Parameter('objective', value='learned')]),
                            ('geometric', []),
                            ('sweep cost', [Parameter('sweep_cost_m', value=0.05)])):
        node = PlannerNode(context=ros_context, parameter_overrides=[
            Parameter('choices_path', value=str(path)), *overrides])
        try:
            _answer(node, name, learned, geometric)
        finally:
            node.close()
            node.destroy_node()
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    by_id = {r['stow_id']: r for r in lines}
    assert [r['success'] for r in lines] == [True] * 3
    # learned: the sweep at 1; geometric: the sweep at 2; a 0.05 m sweep cost: the direct at 0
    assert {k: r['chosen_index'] for k, r in by_id.items()} == \
        {'learned': 1, 'geometric': 2, 'sweep cost': 0}
    assert by_id['geometric']['objective'] == {'dlo': 'geometric', 'confidence_weight': 0.02,
                                               'sweep_cost_m': 0.0}          # the default
    assert by_id['learned']['objective']['dlo'] == 'learned'
    assert by_id['geometric']['objective']['dlo'] == 'geometric'
    assert by_id['sweep cost']['objective']['sweep_cost_m'] == 0.05
    assert by_id['geometric']['dlo_geometric_m'] == pytest.approx(geometric)
    assert 'by geometric DLO + 0.02 x confidence' in by_id['geometric']['reason']
    assert '- 0.05 m per sweep' in by_id['sweep cost']['reason']
