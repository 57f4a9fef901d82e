# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The serving policy without ROS: request limits, the work and response-size budgets, the
sampling of a call, and the fallback dispatch (CP+G where a mode is measured worse)."""

import numpy as np
import pytest

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.online.engine import ForesightEngine
from forest_model.online.fallback import FALLBACK_MODEL, FallbackRule
from forest_model.online.policy import RequestLimits, ServingPolicy
from forest_model.settings import CHECKPOINT
from forest_model.types import StowMode

from .conftest import stow_query


@pytest.fixture(scope='module')
def engine(world_checkpoint):
    return ForesightEngine.load(world_checkpoint)


def test_the_sampling_of_a_call_is_the_checkpoints_with_the_nodes_settings(engine):
    policy = ServingPolicy(engine)
    shipped = engine.model.sampling
    assert policy.sampling() == shipped
    policy.configure(sampling_settings={'direct_strength': 1.0, 'snap_iou': CHECKPOINT})
    got = policy.sampling(steps=3, samples=2, seed=5)
    assert got == shipped.with_(direct_strength=1.0, steps=3, samples=2, seed=5)
    with pytest.raises(ConfigError, match='sweep_strength'):
        policy.configure(sampling_settings={'sweep_strength': 1.5})
    assert policy.sampling().direct_strength == 1.0      # a refused change leaves it


def test_requests_are_held_to_the_limits(engine):
    policy = ServingPolicy(engine, RequestLimits(max_candidates=4, max_work=40,
                                                 max_response_mb=1))
    defaults = engine.model.sampling.with_(steps=10, samples=2, seed=9)
    got = policy.request(2, steps=0, samples=0, seed=-1, defaults=defaults)
    assert (got.steps, got.samples, got.seed) == (10, 2, 9)      # 0 / < 0: the node's
    assert policy.request(1, steps=4, samples=3, seed=1, defaults=defaults).steps == 4
    for k in (0, 5):
        with pytest.raises(InvalidInputError, match=f'K = {k}, expected 1 to 4'):
            policy.request(k, steps=1, samples=1, seed=0, defaults=defaults)
    with pytest.raises(InvalidInputError, match='steps: must be in'):
        policy.request(1, steps=5000, samples=1, seed=0, defaults=defaults)
    assert policy.over_budget == 0
    with pytest.raises(InvalidInputError, match='= 60 exceeds max_work = 40'):
        policy.request(3, steps=10, samples=2, seed=0, defaults=defaults)
    assert policy.over_budget == 1
    labels = np.zeros((300, 400), np.uint16)
    labels[:10, :10] = 1
    policy.check_response(1, labels)                    # 1 x (2 + 6) x 120000 B < 1 MB
    with pytest.raises(InvalidInputError, match='exceeds max_response_mb = 1'):
        policy.check_response(2, labels)
    with pytest.raises(ConfigError, match='max_work'):
        RequestLimits(max_work=0)


def test_a_mode_measured_worse_is_answered_from_cpg(engine, events):
    logged = []
    policy = ServingPolicy(engine)
    policy.configure(fallback_mode='auto', rule=FallbackRule(window=4, min_count=3),
                     log=logged.append)
    sampling = policy.sampling(steps=1, samples=1)
    direct, sweep = events[StowMode.DIRECT_INSERT], events[StowMode.SWEEP_INSERT]
    # no scores yet: FOREST answers
    first = policy.answer(stow_query(direct), [direct.intent], sampling)[0]
    assert first.fallback is None and first.result is first.forest
    changes = [policy.scored(StowMode.DIRECT_INSERT, 0.1, 0.9) for _ in range(3)]
    assert changes[-1] is not None and 'fallback' in changes[-1]
    assert policy.status()['direct_insert_state'] == 'fallback'
    assert policy.status()['sweep_insert_state'] == 'forest'
    # PredictStow: direct inserts from CP+G, sweeps from FOREST, in the request's order
    query = stow_query(direct)
    answers = policy.answer(query, [sweep.intent, direct.intent], sampling)
    assert answers[0].fallback is None and answers[0].result.steps == 1
    assert answers[1].fallback[0].startswith(FALLBACK_MODEL) and answers[1].forest is None
    assert answers[1].result.steps == 0                    # CP+G's answer
    # a topic stow: FOREST predicts too (its self-score decides the way back)
    topic = policy.answer(query, [direct.intent], sampling, always_forest=True)[0]
    assert topic.fallback is not None and topic.forest is not None
    assert topic.result.latency_ms >= topic.forest.latency_ms
    # 'off': FOREST answers whatever the scores say
    policy.configure(fallback_mode='off')
    assert policy.answer(query, [direct.intent], sampling)[0].fallback is None
    # a rule under which the scores no longer fall back is applied to them at once
    policy.configure(fallback_mode='auto', rule=FallbackRule(window=4, min_count=3,
                                                             margin=-1.0), log=logged.append)
    assert policy.fallback_for(StowMode.DIRECT_INSERT) is None and logged
